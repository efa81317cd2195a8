#include "capture/usb_devices.h"

#include <libusb-1.0/libusb.h>

#include <memory>

namespace ensemble::capture {

namespace {

constexpr std::uint8_t kClassVideo = 0x0e;
constexpr std::uint8_t kClassMiscellaneous = 0xef;
constexpr std::uint8_t kSubclassUsb3Vision = 0x05;

std::string SpeedName(int speed) {
  switch (speed) {
    case LIBUSB_SPEED_LOW: return "1.5 Mbit/s (low)";
    case LIBUSB_SPEED_FULL: return "12 Mbit/s (full)";
    case LIBUSB_SPEED_HIGH: return "480 Mbit/s (high)";
    case LIBUSB_SPEED_SUPER: return "5 Gbit/s (super)";
    case LIBUSB_SPEED_SUPER_PLUS: return "10 Gbit/s (super+)";
    default: return "unknown speed";
  }
}

std::string StringDescriptor(libusb_device_handle* handle, std::uint8_t index) {
  if (handle == nullptr || index == 0) return {};
  unsigned char text[256];
  const int n = libusb_get_string_descriptor_ascii(handle, index, text, sizeof text);
  return n > 0 ? std::string(reinterpret_cast<char*>(text), static_cast<std::size_t>(n)) : "";
}

UsbDeviceInfo Describe(libusb_device* device) {
  UsbDeviceInfo info;
  info.bus = libusb_get_bus_number(device);
  std::uint8_t ports[8];
  const int depth = libusb_get_port_numbers(device, ports, sizeof ports);
  info.port_path = std::to_string(info.bus);
  for (int i = 0; i < depth; ++i) info.port_path += (i == 0 ? "-" : ".") + std::to_string(ports[i]);
  info.speed = SpeedName(libusb_get_device_speed(device));
  libusb_device_descriptor descriptor{};
  if (libusb_get_device_descriptor(device, &descriptor) != 0) return info;
  info.vendor_id = descriptor.idVendor;
  info.product_id = descriptor.idProduct;
  std::vector<UsbInterfaceClass> interfaces;
  libusb_config_descriptor* config = nullptr;
  if (libusb_get_active_config_descriptor(device, &config) == 0) {
    for (int i = 0; i < config->bNumInterfaces; ++i) {
      for (int a = 0; a < config->interface[i].num_altsetting; ++a) {
        const auto& alt = config->interface[i].altsetting[a];
        interfaces.push_back({alt.bInterfaceClass, alt.bInterfaceSubClass, alt.bInterfaceProtocol});
      }
    }
    libusb_free_config_descriptor(config);
  }
  info.kind = ClassifyUsbDevice(info.vendor_id, info.product_id, interfaces);
  libusb_device_handle* handle = nullptr;
  if (libusb_open(device, &handle) == 0) {  // needs permission: names are a bonus
    info.manufacturer = StringDescriptor(handle, descriptor.iManufacturer);
    info.product = StringDescriptor(handle, descriptor.iProduct);
    info.serial = StringDescriptor(handle, descriptor.iSerialNumber);
    libusb_close(handle);
  }
  return info;
}

struct ContextDeleter {
  void operator()(libusb_context* c) const { libusb_exit(c); }
};
using Context = std::unique_ptr<libusb_context, ContextDeleter>;

Result<Context> Init() {
  libusb_context* context = nullptr;
  const int error = libusb_init(&context);
  if (error != 0) return Unavailable(std::string("libusb cannot start: ") + libusb_strerror(error));
  return Context(context);
}

}  // namespace

std::string_view UsbKindName(UsbKind kind) {
  switch (kind) {
    case UsbKind::kUvcCamera: return "UVC camera (v4l2)";
    case UsbKind::kUsb3VisionCamera: return "USB3 Vision camera (aravis)";
    case UsbKind::kTriggerBox: return "trigger box";
    case UsbKind::kOther: return "other";
  }
  return "other";
}

UsbKind ClassifyUsbDevice(std::uint16_t vendor_id, std::uint16_t product_id,
                          const std::vector<UsbInterfaceClass>& interfaces) {
  if (vendor_id == kTriggerBoxVendorId && product_id == kTriggerBoxProductId)
    return UsbKind::kTriggerBox;
  for (const UsbInterfaceClass& i : interfaces) {
    if (i.class_code == kClassMiscellaneous && i.subclass == kSubclassUsb3Vision)
      return UsbKind::kUsb3VisionCamera;
  }
  for (const UsbInterfaceClass& i : interfaces) {
    if (i.class_code == kClassVideo) return UsbKind::kUvcCamera;
  }
  return UsbKind::kOther;
}

Result<std::vector<UsbDeviceInfo>> ListUsbDevices() {
  ENSEMBLE_ASSIGN_OR_RETURN(Context context, Init());
  libusb_device** list = nullptr;
  const ssize_t count = libusb_get_device_list(context.get(), &list);
  std::vector<UsbDeviceInfo> devices;
  for (ssize_t i = 0; i < count; ++i) devices.push_back(Describe(list[i]));
  if (list != nullptr) libusb_free_device_list(list, 1);
  return devices;
}

Status WatchUsbDevices(const std::function<void(const UsbDeviceInfo&, bool arrived)>& on_change,
                       const std::function<bool()>& keep_going) {
  if (!libusb_has_capability(LIBUSB_CAP_HAS_HOTPLUG))
    return Status(StatusCode::kUnimplemented, "this libusb has no hot-plug support");
  ENSEMBLE_ASSIGN_OR_RETURN(Context context, Init());
  struct Watch {
    const std::function<void(const UsbDeviceInfo&, bool)>* on_change;
  } watch{&on_change};
  libusb_hotplug_callback_handle handle = 0;
  const int error = libusb_hotplug_register_callback(
      context.get(),
      static_cast<libusb_hotplug_event>(LIBUSB_HOTPLUG_EVENT_DEVICE_ARRIVED |
                                        LIBUSB_HOTPLUG_EVENT_DEVICE_LEFT),
      LIBUSB_HOTPLUG_NO_FLAGS, LIBUSB_HOTPLUG_MATCH_ANY, LIBUSB_HOTPLUG_MATCH_ANY,
      LIBUSB_HOTPLUG_MATCH_ANY,
      [](libusb_context*, libusb_device* device, libusb_hotplug_event event, void* user) {
        (*static_cast<Watch*>(user)->on_change)(Describe(device),
                                                event == LIBUSB_HOTPLUG_EVENT_DEVICE_ARRIVED);
        return 0;
      },
      &watch, &handle);
  if (error != 0)
    return Unavailable(std::string("cannot watch USB hot-plug: ") + libusb_strerror(error));
  while (keep_going()) {
    timeval tick{0, 200'000};
    libusb_handle_events_timeout_completed(context.get(), &tick, nullptr);
  }
  libusb_hotplug_deregister_callback(context.get(), handle);
  return Status::Ok();
}

}  // namespace ensemble::capture
