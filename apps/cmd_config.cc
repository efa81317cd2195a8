// `ensemble config check|default`: validate a studio config, or print the simulated studio's.
#include <iostream>
#include <memory>

#include "apps/commands.h"
#include "core/studio_config.h"

namespace ensemble::apps {

void RegisterConfigCommand(CLI::App& app, RunFn* run) {
  CLI::App* config_cmd =
      app.add_subcommand("config", "Check a studio config, or print a default one");
  config_cmd->require_subcommand(1);

  CLI::App* check = config_cmd->add_subcommand(
      "check", "Validate a studio config: every problem is listed with its file, line and key");
  auto path = std::make_shared<std::string>();
  check->add_option("--config,config", *path, "The studio config (YAML)")->required();
  check->callback([run, path] {
    *run = [path] {
      const auto config = LoadStudioConfig(*path);
      if (!config.ok()) {
        std::cerr << "ensemble config check: " << config.status().message() << "\n";
        return kExitUsage;
      }
      int by_backend[3] = {0, 0, 0};
      for (const auto& c : config->cameras) ++by_backend[static_cast<int>(c.backend)];
      std::cout << *path << ": OK: studio '" << config->studio.name << "', "
                << config->cameras.size() << " cameras (" << by_backend[0] << " aravis, "
                << by_backend[1] << " v4l2, " << by_backend[2] << " sim), " << config->studio.fps
                << " Hz, " << TriggerModeName(config->studio.trigger) << " trigger\n";
      return kExitOk;
    };
  });

  CLI::App* def = config_cmd->add_subcommand(
      "default", "Print the simulated studio's config (a starting point for a real one)");
  auto cameras = std::make_shared<int>(16);
  def->add_option("--cameras", *cameras, "Number of simulated cameras")
      ->check(CLI::Range(1, 256))
      ->capture_default_str();
  def->callback([run, cameras] {
    *run = [cameras] {
      std::cout << "# Ensemble studio config: `ensemble config check FILE` validates it.\n"
                << StudioConfigToYaml(DefaultSimStudioConfig(*cameras));
      return kExitOk;
    };
  });
}

}  // namespace ensemble::apps
