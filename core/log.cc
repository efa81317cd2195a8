#include "core/log.h"

#include <cstdlib>
#include <mutex>

#include <spdlog/sinks/stdout_color_sinks.h>

namespace ensemble::log {

namespace {
std::mutex& Mutex() {
  static std::mutex m;
  return m;
}
spdlog::level::level_enum& CurrentLevel() {
  static spdlog::level::level_enum level = spdlog::level::info;
  return level;
}
}  // namespace

std::shared_ptr<spdlog::logger> Get(std::string_view module) {
  std::lock_guard lock(Mutex());
  const std::string name(module);
  if (auto existing = spdlog::get(name)) return existing;
  auto logger = spdlog::stderr_color_mt(name);
  logger->set_level(CurrentLevel());
  logger->set_pattern("%Y-%m-%d %H:%M:%S.%e %^%-5l%$ [%n] %v");
  return logger;
}

Status SetLevel(std::string_view level) {
  const auto parsed = spdlog::level::from_str(std::string(level));
  // from_str maps unknown names to "off"; only accept "off" when it was asked for.
  if (parsed == spdlog::level::off && level != "off") {
    return InvalidArgument("unknown log level '" + std::string(level) +
                           "'; expected trace, debug, info, warn, error, critical or off");
  }
  std::lock_guard lock(Mutex());
  CurrentLevel() = parsed;
  spdlog::set_level(parsed);
  spdlog::apply_all([parsed](const std::shared_ptr<spdlog::logger>& l) { l->set_level(parsed); });
  return Status::Ok();
}

void InitFromEnvironment() {
  if (const char* env = std::getenv("ENSEMBLE_LOG_LEVEL"); env != nullptr && *env != '\0') {
    if (Status s = SetLevel(env); !s.ok()) {
      Get("core")->warn("ENSEMBLE_LOG_LEVEL ignored: {}", s.message());
    }
  }
}

}  // namespace ensemble::log
