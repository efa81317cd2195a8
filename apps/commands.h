// The `ensemble` subcommands. Each Register* adds one subcommand to the CLI and sets `*run` to
// the function that runs it (returns the process exit code) when it is the one chosen.
#pragma once

#include <functional>

#include <CLI/CLI.hpp>

namespace ensemble::apps {

using RunFn = std::function<int()>;

// Exit codes shared by every subcommand.
constexpr int kExitOk = 0;
constexpr int kExitFailure = 1;  // the work ran and failed (a check, a device, a file)
constexpr int kExitUsage = 2;    // bad flags or a bad config: nothing was done

void RegisterCalibCommand(CLI::App& app, RunFn* run);
// Subcommands of `ensemble calib` (apps/cmd_calib_io.cc, apps/cmd_calib_color.cc).
void RegisterCalibExportImportCommands(CLI::App& calib, RunFn* run);
void RegisterCalibColorCommand(CLI::App& calib, RunFn* run);
void RegisterCamerasCommand(CLI::App& app, RunFn* run);
void RegisterCaptureCommand(CLI::App& app, RunFn* run);
void RegisterConfigCommand(CLI::App& app, RunFn* run);
void RegisterDemoCommand(CLI::App& app, RunFn* run);
void RegisterEditCommand(CLI::App& app, RunFn* run);
void RegisterGazeCommand(CLI::App& app, RunFn* run);
void RegisterReconstructCommand(CLI::App& app, RunFn* run);
// `ensemble reconstruct worker` (apps/cmd_reconstruct_worker.cc), a subcommand of `reconstruct`.
void RegisterReconstructWorkerCommand(CLI::App& reconstruct, RunFn* run);
void RegisterSimCommand(CLI::App& app, RunFn* run);
void RegisterStatusCommand(CLI::App& app, RunFn* run);
void RegisterTakeCommand(CLI::App& app, RunFn* run);

}  // namespace ensemble::apps
