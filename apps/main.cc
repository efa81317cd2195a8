// `ensemble`: the one binary of the studio. A thin dispatcher: each subcommand parses its own
// options and calls into the libraries.
#include <cstdio>
#include <iostream>

#include <CLI/CLI.hpp>

#include "apps/commands.h"
#include "apps/version.h"
#include "core/log.h"
#include "core/memory.h"

int main(int argc, char** argv) {
  ensemble::RetainFreedMemory();
  using namespace ensemble;
  log::InitFromEnvironment();

  CLI::App app{
      "Ensemble: a live capture studio for 3D video. Drives synchronized cameras, records takes,\n"
      "reconstructs textured meshes and gaze, and composes separately captured actors into one\n"
      "interaction. Run `ensemble demo` for the whole pipeline on the simulated studio.",
      "ensemble"};
  app.set_version_flag("--version", std::string("ensemble ") + ENSEMBLE_VERSION + " (" +
                                        ENSEMBLE_GIT_DESCRIBE + ")");
  app.require_subcommand(1);
  std::string log_level;
  app.add_option("--log-level", log_level,
                 "trace, debug, info, warn, error, critical or off (default: $ENSEMBLE_LOG_LEVEL, "
                 "else info); logs go to stderr")
      ->check(CLI::IsMember({"trace", "debug", "info", "warn", "error", "critical", "off"}));
  app.footer("Run `ensemble <command> --help` for the options of a command.");

  apps::RunFn run;
  apps::RegisterCalibCommand(app, &run);
  apps::RegisterCamerasCommand(app, &run);
  apps::RegisterCaptureCommand(app, &run);
  apps::RegisterConfigCommand(app, &run);
  apps::RegisterDemoCommand(app, &run);
  apps::RegisterEditCommand(app, &run);
  apps::RegisterGazeCommand(app, &run);
  apps::RegisterReconstructCommand(app, &run);
  apps::RegisterSimCommand(app, &run);
  apps::RegisterStatusCommand(app, &run);
  apps::RegisterTakeCommand(app, &run);

  // CLI11 would report an unknown command as a missing one; name it instead.
  if (argc > 1 && argv[1][0] != '-') {
    bool known = false;
    std::string names;
    for (const CLI::App* sub : app.get_subcommands({})) {
      known = known || sub->get_name() == argv[1];
      names += (names.empty() ? "" : ", ") + sub->get_name();
    }
    if (!known) {
      std::cerr << "ensemble: unknown command '" << argv[1] << "'; commands: " << names
                << " (see `ensemble --help`)\n";
      return apps::kExitUsage;
    }
  }
  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForAllHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForVersion& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    app.exit(e);
    return apps::kExitUsage;
  }
  if (!log_level.empty()) {
    if (Status s = log::SetLevel(log_level); !s.ok()) {
      std::cerr << "ensemble: " << s.message() << "\n";
      return apps::kExitUsage;
    }
  }
  if (!run) {
    std::cerr << "ensemble: no command given; see `ensemble --help`\n";
    return apps::kExitUsage;
  }
  return run();
}
