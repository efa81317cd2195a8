// `ensemble cameras list [--json] [--watch]`: the GigE Vision and USB3 Vision cameras this host
// reaches (through Aravis), with what a studio config's `address` may name, and the USB devices
// of a studio (UVC and USB3 Vision cameras, the trigger box) with their port and speed.
#include <atomic>
#include <csignal>
#include <cstdio>
#include <iostream>
#include <memory>

#include <nlohmann/json.hpp>

#include "apps/commands.h"
#include "capture/aravis_camera.h"
#include "capture/usb_devices.h"

namespace ensemble::apps {

namespace {

std::atomic<bool> g_interrupted{false};

std::string UsbLine(const capture::UsbDeviceInfo& d) {
  char ids[16];
  std::snprintf(ids, sizeof ids, "%04x:%04x", d.vendor_id, d.product_id);
  std::string line = "USB " + d.port_path + "  " + ids + "  " +
                     std::string(capture::UsbKindName(d.kind)) + "  " + d.speed;
  if (!d.product.empty()) line += "  " + d.manufacturer + " " + d.product;
  if (!d.serial.empty()) line += "  serial " + d.serial;
  return line;
}

nlohmann::json UsbJson(const capture::UsbDeviceInfo& d) {
  return {{"bus", d.bus},
          {"port_path", d.port_path},
          {"speed", d.speed},
          {"vendor_id", d.vendor_id},
          {"product_id", d.product_id},
          {"manufacturer", d.manufacturer},
          {"product", d.product},
          {"serial", d.serial},
          {"kind", std::string(capture::UsbKindName(d.kind))}};
}

int RunCamerasList(bool json, bool all_usb, bool watch) {
  const auto devices = capture::ListAravisDevices();
  const auto usb = capture::ListUsbDevices();
  if (!usb.ok()) std::cerr << "ensemble cameras: " << usb.status().message() << "\n";
  std::vector<capture::UsbDeviceInfo> shown;
  for (const auto& d : usb.ok() ? *usb : std::vector<capture::UsbDeviceInfo>{})
    if (all_usb || d.kind != capture::UsbKind::kOther) shown.push_back(d);
  if (json) {
    nlohmann::json gige = nlohmann::json::array(), usb_out = nlohmann::json::array();
    for (const auto& d : devices) {
      gige.push_back({{"device_id", d.device_id},
                      {"vendor", d.vendor},
                      {"model", d.model},
                      {"serial", d.serial},
                      {"address", d.address},
                      {"protocol", d.protocol}});
    }
    for (const auto& d : shown) usb_out.push_back(UsbJson(d));
    std::cout << nlohmann::json{{"aravis", gige}, {"usb", usb_out}}.dump(2) << "\n";
  } else {
    if (devices.empty()) {
      std::cout << "no GigE Vision or USB3 Vision camera found through Aravis (GigE discovery "
                   "broadcasts on every interface; a camera on another subnet still opens by "
                   "its IP address)\n";
    }
    for (const auto& d : devices) {
      std::cout << d.protocol << "  " << d.vendor << " " << d.model << "  serial " << d.serial
                << "  address " << d.address << "  (id " << d.device_id << ")\n";
    }
    if (usb.ok() && shown.empty())
      std::cout << "no USB camera or trigger box (" << usb->size()
                << " other USB devices; --all-usb lists them)\n";
    for (const auto& d : shown) std::cout << UsbLine(d) << "\n";
  }
  if (!watch) return kExitOk;
  std::signal(SIGINT, [](int) { g_interrupted = true; });
  std::cerr << "watching USB plug and unplug; Ctrl-C stops\n";
  const Status s = capture::WatchUsbDevices(
      [&](const capture::UsbDeviceInfo& d, bool arrived) {
        std::cout << (arrived ? "+ " : "- ") << UsbLine(d) << std::endl;
      },
      [] { return !g_interrupted.load(); });
  if (!s.ok()) {
    std::cerr << "ensemble cameras: " << s.message() << "\n";
    return kExitFailure;
  }
  return kExitOk;
}

}  // namespace

void RegisterCamerasCommand(CLI::App& app, RunFn* run) {
  CLI::App* cameras = app.add_subcommand("cameras", "Find the cameras this host reaches");
  cameras->require_subcommand(1);
  struct Flags {
    bool json = false, all_usb = false, watch = false;
  };
  auto flags = std::make_shared<Flags>();
  CLI::App* list = cameras->add_subcommand(
      "list", "List GigE Vision / USB3 Vision cameras (Aravis), USB cameras and the trigger box");
  list->add_flag("--json", flags->json, "As JSON: {aravis: [...], usb: [...]}");
  list->add_flag("--all-usb", flags->all_usb, "Every USB device, not only a studio's");
  list->add_flag("--watch", flags->watch, "Then follow USB plug and unplug");
  list->callback([run, flags] {
    *run = [flags] { return RunCamerasList(flags->json, flags->all_usb, flags->watch); };
  });
}

}  // namespace ensemble::apps
