// USB devices of a studio, through libusb: UVC cameras (served by V4L2), USB3 Vision cameras
// (served by Aravis) and the trigger box (a CDC-ACM serial port, sync/trigger_box.h), with
// where they are plugged (bus, port path) and at what speed — a USB 2 port under a UXGA camera
// is the first thing to check. Shown by `ensemble cameras list`; `--watch` follows hot-plug.
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "core/status.h"

namespace ensemble::capture {

enum class UsbKind { kUvcCamera, kUsb3VisionCamera, kTriggerBox, kOther };
std::string_view UsbKindName(UsbKind kind);

// The trigger box's USB ids (pid.codes test range until it has its own).
constexpr std::uint16_t kTriggerBoxVendorId = 0x1209;
constexpr std::uint16_t kTriggerBoxProductId = 0xE75E;

struct UsbInterfaceClass {
  std::uint8_t class_code = 0, subclass = 0, protocol = 0;
};

struct UsbDeviceInfo {
  int bus = 0;
  std::string port_path;  // "3-1.2": bus 3, port 1, then port 2 of the hub there
  std::string speed;      // "480 Mbit/s (high)", "5 Gbit/s (super)", ...
  std::uint16_t vendor_id = 0, product_id = 0;
  std::string manufacturer, product, serial;  // empty where the device cannot be opened
  UsbKind kind = UsbKind::kOther;
};

// What a device is, from its ids and its interfaces' classes.
UsbKind ClassifyUsbDevice(std::uint16_t vendor_id, std::uint16_t product_id,
                          const std::vector<UsbInterfaceClass>& interfaces);

// Every USB device on the host; an error only when libusb cannot start (no USB at all is an
// empty list).
Result<std::vector<UsbDeviceInfo>> ListUsbDevices();

// Calls `on_change(device, arrived)` for every plug and unplug until `keep_going()` is false
// (polled every 200 ms). Unimplemented where libusb has no hot-plug support.
Status WatchUsbDevices(const std::function<void(const UsbDeviceInfo&, bool arrived)>& on_change,
                       const std::function<bool()>& keep_going);

}  // namespace ensemble::capture
