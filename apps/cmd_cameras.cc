// `ensemble cameras list [--json]`: the GigE Vision and USB3 Vision cameras this host reaches
// (through Aravis), with what a studio config's `address` may name.
#include <iostream>
#include <memory>

#include <nlohmann/json.hpp>

#include "apps/commands.h"
#include "capture/aravis_camera.h"

namespace ensemble::apps {

namespace {

int RunCamerasList(bool json) {
  const auto devices = capture::ListAravisDevices();
  if (json) {
    nlohmann::json out = nlohmann::json::array();
    for (const auto& d : devices) {
      out.push_back({{"device_id", d.device_id},
                     {"vendor", d.vendor},
                     {"model", d.model},
                     {"serial", d.serial},
                     {"address", d.address},
                     {"protocol", d.protocol}});
    }
    std::cout << out.dump(2) << "\n";
    return kExitOk;
  }
  if (devices.empty()) {
    std::cout << "no GigE Vision or USB3 Vision camera found (GigE discovery broadcasts on every "
                 "interface; a camera on another subnet still opens by its IP address)\n";
    return kExitOk;
  }
  for (const auto& d : devices) {
    std::cout << d.protocol << "  " << d.vendor << " " << d.model << "  serial " << d.serial
              << "  address " << d.address << "  (id " << d.device_id << ")\n";
  }
  return kExitOk;
}

}  // namespace

void RegisterCamerasCommand(CLI::App& app, RunFn* run) {
  CLI::App* cameras = app.add_subcommand("cameras", "Find the cameras this host reaches");
  cameras->require_subcommand(1);
  auto json = std::make_shared<bool>(false);
  CLI::App* list =
      cameras->add_subcommand("list", "List GigE Vision and USB3 Vision cameras (Aravis)");
  list->add_flag("--json", *json, "As a JSON array");
  list->callback([run, json] { *run = [json] { return RunCamerasList(*json); }; });
}

}  // namespace ensemble::apps
