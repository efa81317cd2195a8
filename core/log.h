// The logging façade: per-module spdlog loggers writing to stderr (libraries never print to
// stdout, which belongs to the CLI's own output).
//
//   auto log = ensemble::log::Get("capture");
//   log->warn("{}: {} frames lost", ToString(id), lost);
//
// The level comes from ENSEMBLE_LOG_LEVEL (trace, debug, info, warn, error, critical, off),
// overridden by the CLI's --log-level. Per-frame paths update counters instead of logging.
#pragma once

#include <memory>
#include <string_view>

#include <spdlog/spdlog.h>

#include "core/status.h"

namespace ensemble::log {

// The logger of one module ("capture", "sync", ...), created on first use.
std::shared_ptr<spdlog::logger> Get(std::string_view module);

// Sets the level of every logger, present and future. Unknown names are an error.
Status SetLevel(std::string_view level);

// Applies ENSEMBLE_LOG_LEVEL when set; an invalid value is reported and ignored.
void InitFromEnvironment();

}  // namespace ensemble::log
