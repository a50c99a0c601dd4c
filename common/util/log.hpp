#pragma once
// Logging through spdlog: one setup call per executable.
#include <string>
#include <string_view>

namespace lmt {

/// Sets the default spdlog logger: name, level ("trace".."off"); throws ConfigError on a bad level.
void setup_logging(std::string_view program, std::string_view level);

/// The spdlog level ("trace".."off") as its number (0 trace .. 6 off, spdlog::level::level_enum):
/// throws ConfigError naming --log-level and the allowed words.
int log_level_from(std::string_view level);

/// At most `max_bytes` of `s`, for a log line or a message quoting outside input: the prefix and
/// how long the whole was.
std::string bounded(std::string_view s, std::size_t max_bytes = 200);

}  // namespace lmt
