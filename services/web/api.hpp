#pragma once
// lmt-web's HTTP API without transport: what a request must look like, the errors it gets, the
// operator token, Server-Sent Events framing and the catalogue as JSON. No DDS, no sockets:
// tests/unit/test_web checks it, tests/fuzz/fuzz_inputs runs the request parser on any bytes.
#include <optional>
#include <stdexcept>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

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
/// One person of the console: who (client::check_operator_name's form), whether their role may
/// command (operator) or only look (observer), and their token.
struct WebOperator {
  std::string name;
  bool may_command = false;
  std::string token;
};
/// At most this many operators in a token file.
inline constexpr std::size_t kMaxOperators = 64;
/// The token file's operators. One per line, `NAME ROLE TOKEN` (ROLE `operator` or `observer`;
/// TOKEN at least 16 characters without blanks; blank lines and lines starting with `#` are
/// skipped); names and tokens unique; at most kMaxOperators. As before, a file of one token alone
/// on its first line is one operator named "operator". ConfigError, naming the file, the line and
/// what is allowed, when the file cannot be read, is not a regular file, group or others may read
/// or write it (mode & 077, as ssh refuses a private key: the message names its mode and
/// `chmod 600`), or a line is not of that form.
std::vector<WebOperator> load_operators(const std::string& path);
/// The lines of a token file already read (`path` names it in the messages).
std::vector<WebOperator> parse_operators(const std::string& content, const std::string& path);
/// The operator whose token `token` is, nullptr for none. Every operator's token is compared, each
/// in time that depends on the lengths only (token_equal), whichever matches: the time tells
/// neither which one nor where a guess differed.
const WebOperator* find_operator(const std::vector<WebOperator>& operators, std::string_view token);

/// The Host header check against DNS rebinding (a page of another site whose name resolves to
/// 127.0.0.1 sends its own name as Host). Allowed: 127.0.0.1, localhost, [::1] and the bind host,
/// each with the bind port; every `--allowed-host` NAME (with the bind port or none) or
/// NAME:PORT (exactly). Names compare case-insensitively. Anything else, a missing Host
/// included, is refused.
class HostCheck {
 public:
  /// `names`: the --allowed-host values, each checked by check_allowed_host (ConfigError).
  HostCheck(const std::string& bind_host, int port, const std::vector<std::string>& names);
  /// Throws ApiError 421 "Host" naming the value and what is allowed (400 when there is none).
  void check(const std::optional<std::string>& host) const;
  /// "127.0.0.1:8080, localhost:8080, ..." (for the message and the log).
  std::string allowed() const;

 private:
  std::vector<std::pair<std::string, std::optional<int>>> allowed_;  ///< (lower-case name, port; none: any of PORT or none)
  int port_;
};
/// An --allowed-host value: NAME or NAME:PORT, NAME 1-253 characters of A-Z a-z 0-9 . - (a DNS
/// name or an IPv4 address) or [IPv6]; PORT in [1, 65535]. Else ConfigError naming the flag.
std::pair<std::string, std::optional<int>> check_allowed_host(const std::string& value);

/// The headers every answer carries: `csp` with `frame-ancestors 'none'` merged in (an existing
/// frame-ancestors directive replaced), X-Frame-Options DENY, X-Content-Type-Options nosniff. No
/// page may frame the console (clickjacking of its controls).
std::vector<std::pair<std::string, std::string>> security_headers(std::string_view csp);

/// One Server-Sent Event: "event: NAME\ndata: ...\n\n" (data must be one line: compact JSON).
std::string sse_frame(std::string_view event, std::string_view data);

/// The catalogue as [{"name", "ra_deg", "dec_deg", "vmag"}], brightest first.
OJson catalogue_json(const astro::Catalogue& catalogue);

/// The star a ControllerStatus target names: a catalogue star, or "RA <deg> Dec <deg>" as the
/// ephemeris names coordinates; nullopt for anything else (no target, a fixed slew).
std::optional<astro::Star> target_star(const astro::Catalogue& catalogue, const std::string& target);

}  // namespace lmt::web
