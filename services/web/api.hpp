#pragma once
// lmt-web's HTTP API without transport: what a request must look like, the errors it gets, the
// operator token, Server-Sent Events framing and the catalogue as JSON. No DDS, no sockets:
// tests/unit/test_web checks it, tests/fuzz/fuzz_inputs runs the request parser on any bytes.
#include <optional>
#include <stdexcept>
#include <string>
#include <string_view>

#include "astro/catalogue.hpp"
#include "client/command.hpp"

namespace lmt::web {

using client::OJson;

/// A request refused before anything is sent: the HTTP status (4xx), the field at fault
/// ("body", "mount", "name", "args", "token", ...) and a message a person can act on.
class ApiError : public std::runtime_error {
 public:
  ApiError(int status, std::string field, const std::string& message)
      : std::runtime_error(message), status_(status), field_(std::move(field)) {}
  int status() const { return status_; }
  const std::string& field() const { return field_; }

 private:
  int status_;
  std::string field_;
};

/// {"error": message, "field": field, "status": status}.
OJson error_json(const ApiError& e);

/// POST /api/commands: {"mount": ID, "name": NAME, "args": {...}}; "mount" may be left out (then
/// `default_mount`), "args" too (then {}). Anything else is an ApiError 400 naming the field: the
/// body is not JSON or not an object, an unknown key, a mount id that is not 1-64 characters, a
/// name that is not one of client::operator_command_names(), args that are not an object. The
/// owner checks the arguments' values (and answers REJECTED with its reason).
struct CommandRequest {
  std::string mount, name;
  OJson args = OJson::object();
};
CommandRequest parse_command_request(std::string_view body, const std::string& default_mount);

/// The field an owner's refusal names: "args.F" for a reason starting "NAME.F: ..." (as the owners
/// word them, service/operator_args), else "args".
std::string refusal_field(const std::string& name, const std::string& reason);

/// A mount id from a query (?mount=ID): 1-64 printable characters, else ApiError 400 "mount".
std::string check_mount_id(const std::string& id);

/// The operator token from an Authorization header ("Bearer TOKEN"); nullopt when absent or of
/// another scheme.
std::optional<std::string> bearer_token(std::string_view header);
/// a == b in time that depends on the lengths only, never on where they differ.
bool token_equal(std::string_view a, std::string_view b);
/// The token file's content: its first line without surrounding whitespace; ConfigError when
/// the file cannot be read or the token is shorter than 16 characters.
std::string load_token(const std::string& path);

/// One Server-Sent Event: "event: NAME\ndata: ...\n\n" (data must be one line: compact JSON).
std::string sse_frame(std::string_view event, std::string_view data);

/// The catalogue as [{"name", "ra_deg", "dec_deg", "vmag"}], brightest first.
OJson catalogue_json(const astro::Catalogue& catalogue);

/// The star a ControllerStatus target names: a catalogue star, or "RA <deg> Dec <deg>" as the
/// ephemeris names coordinates; nullopt for anything else (no target, a fixed slew).
std::optional<astro::Star> target_star(const astro::Catalogue& catalogue, const std::string& target);

}  // namespace lmt::web
