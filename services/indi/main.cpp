// indi_lmt_telescope: the LMT as an INDI telescope under indiserver (libindi 1.9.9). The driver
// is one global object; libindidriver provides main() and routes the clients' requests to it.
// stdout is indiserver's XML channel: nothing else writes there (logs go to stderr).
#include <memory>

#include "lmt_telescope.hpp"

static std::unique_ptr<lmt::indi::LmtTelescope> lmt_telescope(new lmt::indi::LmtTelescope());
