#include "util/log.hpp"

#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>

#include "util/config.hpp"

namespace lmt {

int log_level_from(std::string_view level) {
  const auto lvl = spdlog::level::from_str(std::string(level));
  if (lvl == spdlog::level::off && level != "off")
    throw ConfigError("--log-level: '" + std::string(level) +
                      "' is not one of: trace, debug, info, warn, error, critical, off");
  return static_cast<int>(lvl);
}

void setup_logging(std::string_view program, std::string_view level) {
  const auto lvl = static_cast<spdlog::level::level_enum>(log_level_from(level));
  spdlog::drop(std::string(program));  // set up again (a test's second process in one)
  auto logger = spdlog::stderr_color_mt(std::string(program));
  logger->set_pattern("%Y-%m-%dT%H:%M:%S.%e %n[%P] %^%l%$: %v");
  logger->set_level(lvl);
  spdlog::set_default_logger(logger);
}

std::string bounded(std::string_view s, std::size_t max_bytes) {
  if (s.size() <= max_bytes) return std::string(s);
  return fmt::format("{}... ({} bytes in all)", s.substr(0, max_bytes), s.size());
}

}  // namespace lmt
