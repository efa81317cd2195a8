#include "capture/aravis_camera.h"

#include <arv.h>

#include <algorithm>
#include <cstring>
#include <fstream>

#include "core/log.h"

namespace ensemble::capture {

namespace {

ArvCamera* AsCamera(void* p) {
  return static_cast<ArvCamera*>(p);
}
ArvStream* AsStream(void* p) {
  return static_cast<ArvStream*>(p);
}

// The GError's message (freed), or empty when there was none.
std::string TakeError(GError*& error) {
  if (error == nullptr) return {};
  std::string message = error->message ? error->message : "unknown error";
  g_clear_error(&error);
  return message;
}

FrameStatus StatusFromBuffer(ArvBufferStatus status) {
  switch (status) {
    case ARV_BUFFER_STATUS_SUCCESS: return FrameStatus::kOk;
    case ARV_BUFFER_STATUS_MISSING_PACKETS:
    case ARV_BUFFER_STATUS_WRONG_PACKET_ID: return FrameStatus::kMissingPackets;
    case ARV_BUFFER_STATUS_SIZE_MISMATCH: return FrameStatus::kSizeMismatch;
    case ARV_BUFFER_STATUS_ABORTED:
    case ARV_BUFFER_STATUS_CLEARED: return FrameStatus::kAborted;
    default: return FrameStatus::kTimeout;
  }
}

std::int64_t KernelReceiveBufferMax() {
  std::ifstream in("/proc/sys/net/core/rmem_max");
  std::int64_t bytes = 0;
  in >> bytes;
  return bytes;
}

}  // namespace

Status AravisOptions::Validate() const {
  if (socket_buffer_bytes < 0) return InvalidArgument("socket_buffer_bytes must be ≥ 0");
  if (packet_size_bytes != 0 && (packet_size_bytes < 576 || packet_size_bytes > 16384))
    return InvalidArgument("packet_size_bytes must be 0 (negotiate) or 576..16384");
  if (packet_delay_ns < 0) return InvalidArgument("packet_delay_ns must be ≥ 0");
  if (stall_timeout.count() < 50) return InvalidArgument("stall_timeout must be ≥ 50 ms");
  return Status::Ok();
}

Result<std::unique_ptr<AravisCamera>> AravisCamera::Open(CameraId id, const std::string& address,
                                                         AravisOptions options) {
  ENSEMBLE_RETURN_IF_ERROR(options.Validate());
  if (address.empty()) {
    return InvalidArgument(ToString(id) +
                           ": an aravis camera needs an address (IP address, device id or serial; "
                           "`ensemble cameras list` shows them)");
  }
  std::unique_ptr<AravisCamera> camera(new AravisCamera());
  camera->id_ = id;
  camera->address_ = address;
  camera->options_ = options;
  ENSEMBLE_RETURN_IF_ERROR(camera->Connect());
  return camera;
}

AravisCamera::~AravisCamera() {
  Disconnect();
}

std::string AravisCamera::description() const {
  return vendor_ + " " + model_ + " " + serial_ + " at " + address_;
}

Status AravisCamera::Connect() {
  GError* error = nullptr;
  ArvCamera* camera = arv_camera_new(address_.c_str(), &error);
  if (camera == nullptr) {
    return Unavailable(ToString(id_) + ": no camera answers at '" + address_ + "' (" +
                       TakeError(error) +
                       "); check the address, the cable and the camera's power "
                       "(`ensemble cameras list` shows the cameras this host reaches)");
  }
  camera_ = camera;
  auto text = [&](const char* value) { return std::string(value ? value : "?"); };
  vendor_ = text(arv_camera_get_vendor_name(camera, nullptr));
  model_ = text(arv_camera_get_model_name(camera, nullptr));
  serial_ = text(arv_camera_get_device_serial_number(camera, nullptr));
  is_gige_ = arv_camera_is_gv_device(camera);
  control_lost_ = false;
  gone_ = false;
  control_lost_handler_ = g_signal_connect(arv_camera_get_device(camera), "control-lost",
                                           G_CALLBACK(+[](ArvDevice*, gpointer flag) {
                                             static_cast<std::atomic<bool>*>(flag)->store(true);
                                           }),
                                           &control_lost_);

  // PTP where the camera has it: device timestamps then share the studio's time base.
  if (options_.enable_ptp) {
    for (const char* feature : {"PtpEnable", "GevIEEE1588"}) {
      if (arv_camera_is_feature_available(camera, feature, nullptr)) {
        arv_camera_set_boolean(camera, feature, TRUE, &error);
        if (const std::string e = TakeError(error); !e.empty())
          log::Get("capture")->warn("{}: cannot enable {}: {}", ToString(id_), feature, e);
        break;
      }
    }
  }
  if (arv_camera_is_feature_available(camera, "GevTimestampTickFrequency", nullptr)) {
    const gint64 hz = arv_camera_get_integer(camera, "GevTimestampTickFrequency", nullptr);
    if (hz > 0) timestamp_tick_hz_ = static_cast<double>(hz);
  }
  return Status::Ok();
}

void AravisCamera::Disconnect() {
  (void)Stop();
  if (camera_ == nullptr) return;
  if (control_lost_handler_ != 0)
    g_signal_handler_disconnect(arv_camera_get_device(AsCamera(camera_)), control_lost_handler_);
  control_lost_handler_ = 0;
  // A gone camera's heartbeat thread may be emitting control-lost, holding a reference: were
  // ours the last but that one, the device would be finalized on that thread, which then joins
  // itself. Kept until this object goes, long after any emission.
  if (gone_) {
    retired_cameras_.push_back(camera_);
  } else {
    g_object_unref(camera_);
  }
  camera_ = nullptr;
}

Status AravisCamera::Reopen() {
  std::lock_guard control(control_mutex_);
  Disconnect();
  ENSEMBLE_RETURN_IF_ERROR(Connect());
  if (configured_) {
    if (Status s = ApplySettings(); !s.ok()) {
      Disconnect();
      return s;
    }
  }
  return Status::Ok();
}

Status AravisCamera::Configure(const CameraSettings& settings) {
  if (running_)
    return FailedPrecondition(ToString(id_) + ": stop the camera before configuring it");
  ENSEMBLE_RETURN_IF_ERROR(settings.Validate());
  if (camera_ == nullptr) return Unavailable(ToString(id_) + ": the camera is not connected");
  const CameraSettings previous = settings_;
  settings_ = settings;
  if (Status s = ApplySettings(); !s.ok()) {
    settings_ = previous;
    return s;
  }
  configured_ = true;
  return Status::Ok();
}

Status AravisCamera::ApplySettings() {
  ArvCamera* camera = AsCamera(camera_);
  GError* error = nullptr;
  const CameraSettings& s = settings_;
  const std::string who = ToString(id_) + " (" + model_ + " " + serial_ + ")";
  auto failed = [&](const std::string& what) -> Status {
    const std::string e = TakeError(error);
    if (e.empty()) return Status::Ok();
    return Unavailable(who + ": " + what + ": " + e);
  };

  gint min_w = 0, max_w = 0, min_h = 0, max_h = 0;
  arv_camera_get_width_bounds(camera, &min_w, &max_w, &error);
  arv_camera_get_height_bounds(camera, &min_h, &max_h, &error);
  ENSEMBLE_RETURN_IF_ERROR(failed("reading the image size limits"));
  const gint step_w = std::max(1, arv_camera_get_width_increment(camera, nullptr));
  const gint step_h = std::max(1, arv_camera_get_height_increment(camera, nullptr));
  if (s.width_px < min_w || s.width_px > max_w || s.height_px < min_h || s.height_px > max_h ||
      s.width_px % step_w != 0 || s.height_px % step_h != 0) {
    return InvalidArgument(who + ": " + std::to_string(s.width_px) + "x" +
                           std::to_string(s.height_px) + " is impossible: width " +
                           std::to_string(min_w) + ".." + std::to_string(max_w) + " in steps of " +
                           std::to_string(step_w) + ", height " + std::to_string(min_h) + ".." +
                           std::to_string(max_h) + " in steps of " + std::to_string(step_h));
  }
  arv_camera_set_region(camera, 0, 0, s.width_px, s.height_px, &error);
  ENSEMBLE_RETURN_IF_ERROR(failed("setting the image size"));

  const std::string format(PixelFormatName(s.pixel_format));
  guint n_formats = 0;
  const char** formats =
      arv_camera_dup_available_pixel_formats_as_strings(camera, &n_formats, &error);
  ENSEMBLE_RETURN_IF_ERROR(failed("reading the pixel formats"));
  std::string available;
  bool supported = false;
  for (guint i = 0; i < n_formats; ++i) {
    available += (i ? ", " : "") + std::string(formats[i]);
    supported = supported || format == formats[i];
  }
  g_free(formats);
  if (!supported)
    return InvalidArgument(who + ": pixel format " + format + " is not offered; it has " +
                           available);
  arv_camera_set_pixel_format_from_string(camera, format.c_str(), &error);
  ENSEMBLE_RETURN_IF_ERROR(failed("setting the pixel format"));

  if (arv_camera_is_exposure_time_available(camera, nullptr)) {
    double min_us = 0, max_us = 0;
    arv_camera_get_exposure_time_bounds(camera, &min_us, &max_us, &error);
    ENSEMBLE_RETURN_IF_ERROR(failed("reading the exposure limits"));
    if (s.exposure_us < min_us || s.exposure_us > max_us) {
      return InvalidArgument(who + ": exposure " + std::to_string(s.exposure_us) +
                             " us is outside the camera's " + std::to_string(min_us) + ".." +
                             std::to_string(max_us) + " us");
    }
    arv_camera_set_exposure_time(camera, s.exposure_us, &error);
    ENSEMBLE_RETURN_IF_ERROR(failed("setting the exposure"));
  }
  if (arv_camera_is_gain_available(camera, nullptr)) {
    double min_db = 0, max_db = 0;
    arv_camera_get_gain_bounds(camera, &min_db, &max_db, &error);
    ENSEMBLE_RETURN_IF_ERROR(failed("reading the gain limits"));
    if (s.gain_db < min_db || s.gain_db > max_db) {
      return InvalidArgument(who + ": gain " + std::to_string(s.gain_db) +
                             " dB is outside the camera's " + std::to_string(min_db) + ".." +
                             std::to_string(max_db) + " dB");
    }
    arv_camera_set_gain(camera, s.gain_db, &error);
    ENSEMBLE_RETURN_IF_ERROR(failed("setting the gain"));
  } else if (s.gain_db != 0) {
    return InvalidArgument(who + ": the camera has no gain control; set gain_db to 0");
  }

  arv_camera_set_acquisition_mode(camera, ARV_ACQUISITION_MODE_CONTINUOUS, &error);
  ENSEMBLE_RETURN_IF_ERROR(failed("setting continuous acquisition"));
  switch (s.trigger) {
    case TriggerMode::kFreeRun:
      arv_camera_clear_triggers(camera, &error);
      ENSEMBLE_RETURN_IF_ERROR(failed("switching the triggers off"));
      if (arv_camera_is_frame_rate_available(camera, nullptr)) {
        arv_camera_set_frame_rate(camera, s.fps, &error);
        ENSEMBLE_RETURN_IF_ERROR(failed("setting the frame rate"));
      }
      break;
    case TriggerMode::kSoftware:
      if (!arv_camera_is_software_trigger_supported(camera, nullptr))
        return InvalidArgument(who + ": the camera has no software trigger");
      arv_camera_set_trigger(camera, "Software", &error);
      ENSEMBLE_RETURN_IF_ERROR(failed("selecting the software trigger"));
      break;
    case TriggerMode::kHardware:
      arv_camera_set_trigger(camera, "Line1", &error);
      ENSEMBLE_RETURN_IF_ERROR(failed("selecting the hardware trigger on Line1"));
      break;
  }

  // What the camera took, read back: a device that silently rounds is caught here.
  gint x = 0, y = 0, w = 0, h = 0;
  arv_camera_get_region(camera, &x, &y, &w, &h, &error);
  const char* format_now = arv_camera_get_pixel_format_as_string(camera, &error);
  ENSEMBLE_RETURN_IF_ERROR(failed("reading the settings back"));
  if (w != s.width_px || h != s.height_px || format_now == nullptr || format != format_now) {
    return Unavailable(who + ": the camera reports " + std::to_string(w) + "x" + std::to_string(h) +
                       " " + (format_now ? format_now : "?") + " after being set to " +
                       std::to_string(s.width_px) + "x" + std::to_string(s.height_px) + " " +
                       format);
  }
  return Status::Ok();
}

Status AravisCamera::ConfigureTransport() {
  if (!is_gige_) return Status::Ok();
  ArvCamera* camera = AsCamera(camera_);
  GError* error = nullptr;
  if (options_.disable_packet_socket)
    arv_camera_gv_set_stream_options(camera, ARV_GV_STREAM_OPTION_PACKET_SOCKET_DISABLED);
  if (options_.packet_size_bytes > 0) {
    arv_camera_gv_set_packet_size(camera, options_.packet_size_bytes, &error);
  } else {
    (void)arv_camera_gv_auto_packet_size(camera, &error);  // the largest that passes the link
  }
  if (const std::string e = TakeError(error); !e.empty())
    return Unavailable(ToString(id_) + ": negotiating the packet size: " + e);
  if (options_.packet_delay_ns > 0) {
    arv_camera_gv_set_packet_delay(camera, options_.packet_delay_ns, &error);
    if (const std::string e = TakeError(error); !e.empty())
      return Unavailable(ToString(id_) + ": setting the inter-packet delay: " + e);
  }
  return Status::Ok();
}

Status AravisCamera::Start() {
  if (running_) return FailedPrecondition(ToString(id_) + ": already running");
  if (!configured_) return FailedPrecondition(ToString(id_) + ": configure the camera first");
  if (camera_ == nullptr) return Unavailable(ToString(id_) + ": the camera is not connected");
  ENSEMBLE_RETURN_IF_ERROR(ConfigureTransport());
  ArvCamera* camera = AsCamera(camera_);
  GError* error = nullptr;
  const guint payload = arv_camera_get_payload(camera, &error);
  if (const std::string e = TakeError(error); !e.empty())
    return Unavailable(ToString(id_) + ": reading the payload size: " + e);
  ArvStream* stream = arv_camera_create_stream(camera, nullptr, nullptr, &error);
  if (stream == nullptr)
    return Unavailable(ToString(id_) + ": cannot open a stream: " + TakeError(error));
  if (is_gige_) {
    const std::int64_t wanted =
        options_.socket_buffer_bytes > 0 ? options_.socket_buffer_bytes : std::int64_t{4} * payload;
    if (const std::int64_t kernel_max = KernelReceiveBufferMax();
        kernel_max > 0 && kernel_max < wanted) {
      log::Get("capture")->warn(
          "{}: net.core.rmem_max is {} bytes, the stream wants {}: packets will be lost under "
          "load; raise it with `sysctl -w net.core.rmem_max={} net.core.rmem_default={}` (the "
          "default also covers a stream's first frame, received before the size is set)",
          ToString(id_), kernel_max, wanted, wanted, wanted);
    }
    g_object_set(stream, "socket-buffer", ARV_GV_STREAM_SOCKET_BUFFER_FIXED, "socket-buffer-size",
                 static_cast<gint>(wanted), "packet-resend",
                 options_.packet_resend ? ARV_GV_STREAM_PACKET_RESEND_ALWAYS
                                        : ARV_GV_STREAM_PACKET_RESEND_NEVER,
                 nullptr);
  }
  for (int i = 0; i < settings_.buffer_count; ++i)
    arv_stream_push_buffer(stream, arv_buffer_new_allocate(payload));

  if (arv_camera_are_chunks_available(camera, nullptr) &&
      arv_camera_is_feature_available(camera, "ChunkTimestamp", nullptr)) {
    arv_camera_set_chunks(camera, "Timestamp", &error);
    if (const std::string e = TakeError(error); e.empty()) {
      chunk_parser_ = arv_camera_create_chunk_parser(camera);
    } else {
      log::Get("capture")->warn("{}: cannot enable the timestamp chunk: {}", ToString(id_), e);
    }
  }
  arv_camera_start_acquisition(camera, &error);
  if (const std::string e = TakeError(error); !e.empty()) {
    g_object_unref(stream);
    return Unavailable(ToString(id_) + ": cannot start acquisition: " + e);
  }
  {
    std::lock_guard lock(mutex_);
    stream_ = stream;
    last_frame_time_ = std::chrono::steady_clock::now();
    unanswered_trigger_since_.reset();
  }
  running_ = true;
  return Status::Ok();
}

Status AravisCamera::Stop() {
  if (!running_) return Status::Ok();
  running_ = false;
  GError* error = nullptr;
  if (!gone_) arv_camera_stop_acquisition(AsCamera(camera_), &error);
  const std::string stop_error = TakeError(error);
  void* stream = nullptr;
  {
    std::lock_guard lock(mutex_);
    closed_stream_underruns_ += StreamUnderruns();
    std::swap(stream, stream_);
  }
  // Outside the lock: it joins the receive thread and may wait on a dead camera's control
  // channel, while health() must answer at once.
  g_object_unref(stream);
  if (chunk_parser_ != nullptr) g_object_unref(chunk_parser_);
  chunk_parser_ = nullptr;
  if (!stop_error.empty())
    return Unavailable(ToString(id_) + ": stopping acquisition: " + stop_error);
  return Status::Ok();
}

std::int64_t AravisCamera::StreamUnderruns() const {
  if (stream_ == nullptr) return 0;
  return static_cast<std::int64_t>(
      arv_stream_get_info_uint64_by_name(AsStream(stream_), "n_underruns"));
}

Frame AravisCamera::FrameFromBuffer(void* raw) {
  ArvBuffer* buffer = static_cast<ArvBuffer*>(raw);
  Frame frame;
  frame.meta.camera_id = id_;
  frame.meta.camera_frame_id = arv_buffer_get_frame_id(buffer);
  frame.meta.status = StatusFromBuffer(arv_buffer_get_status(buffer));
  frame.meta.exposure_us = static_cast<std::uint32_t>(settings_.exposure_us);
  frame.meta.gain_db = static_cast<float>(settings_.gain_db);
  std::int64_t device_ns = static_cast<std::int64_t>(arv_buffer_get_timestamp(buffer));
  if (chunk_parser_ != nullptr && arv_buffer_has_chunks(buffer)) {
    GError* error = nullptr;
    const gint64 ticks = arv_chunk_parser_get_integer_value(
        static_cast<ArvChunkParser*>(chunk_parser_), buffer, "ChunkTimestamp", &error);
    if (TakeError(error).empty())
      device_ns = static_cast<std::int64_t>(static_cast<double>(ticks) * 1e9 / timestamp_tick_hz_);
  }
  frame.meta.device_ns = DeviceNs(device_ns);
  // Aravis stamps the reception on CLOCK_REALTIME, the host clock of every Ensemble timestamp.
  const std::uint64_t received_ns = arv_buffer_get_system_timestamp(buffer);
  frame.meta.host_ns =
      received_ns != 0 ? HostNs(static_cast<std::int64_t>(received_ns)) : HostNow();

  size_t size = 0;
  const auto* data = static_cast<const std::uint8_t*>(arv_buffer_get_data(buffer, &size));
  const std::size_t expected = static_cast<std::size_t>(settings_.width_px) * settings_.height_px *
                               BytesPerPixel(settings_.pixel_format);
  bool size_differs = false;
  if (frame.meta.status == FrameStatus::kOk &&
      arv_buffer_get_payload_type(buffer) == ARV_BUFFER_PAYLOAD_TYPE_IMAGE) {
    const int reported_w = arv_buffer_get_image_width(buffer);
    const int reported_h = arv_buffer_get_image_height(buffer);
    size_differs =
        reported_w != 0 && (reported_w != settings_.width_px || reported_h != settings_.height_px);
  }
  if (frame.meta.status == FrameStatus::kOk && (size < expected || size_differs))
    frame.meta.status = FrameStatus::kSizeMismatch;
  std::vector<std::uint8_t> pixels(expected, 0);
  if (data != nullptr) std::memcpy(pixels.data(), data, std::min(size, expected));
  frame.image = std::move(Image::FromBytes(settings_.width_px, settings_.height_px,
                                           settings_.pixel_format, std::move(pixels))
                              .value());
  return frame;
}

Result<std::optional<Frame>> AravisCamera::NextFrame(std::chrono::milliseconds timeout) {
  if (!running_) return FailedPrecondition(ToString(id_) + ": not running");
  if (gone_) return Unavailable(ToString(id_) + ": the camera is gone; re-open it");
  ArvBuffer* buffer = arv_stream_timeout_pop_buffer(
      AsStream(stream_), static_cast<guint64>(std::max<std::int64_t>(timeout.count(), 0)) * 1000);
  const auto now = std::chrono::steady_clock::now();
  if (buffer != nullptr) {
    Frame frame = FrameFromBuffer(buffer);
    arv_stream_push_buffer(AsStream(stream_), buffer);  // back into the pool
    std::lock_guard lock(mutex_);
    last_frame_time_ = now;
    unanswered_trigger_since_.reset();
    ++health_.frames_delivered;
    if (frame.meta.status != FrameStatus::kOk) ++health_.frames_damaged;
    return std::optional<Frame>(std::move(frame));
  }
  std::lock_guard lock(mutex_);
  std::string why;
  if (control_lost_) {
    why = "Aravis lost the control channel";
  } else if (settings_.trigger == TriggerMode::kFreeRun &&
             now - last_frame_time_ > options_.stall_timeout) {
    why = "no frame for " + std::to_string(options_.stall_timeout.count()) + " ms";
  } else if (unanswered_trigger_since_ &&
             now - *unanswered_trigger_since_ > options_.stall_timeout) {
    why = "a trigger unanswered for " + std::to_string(options_.stall_timeout.count()) + " ms";
  }
  if (why.empty()) return std::optional<Frame>();
  gone_ = true;
  ++health_.disconnects;
  return Unavailable(ToString(id_) + " (" + description() + "): " + why +
                     "; the camera is unplugged, powered off or its link is down");
}

Status AravisCamera::SoftwareTrigger() {
  std::unique_lock control(control_mutex_, std::try_to_lock);
  if (!control.owns_lock()) return Unavailable(ToString(id_) + ": being re-opened");
  if (!running_) return FailedPrecondition(ToString(id_) + ": not running");
  // A gone camera would block the trigger thread for the control channel's timeouts.
  if (gone_) return Unavailable(ToString(id_) + ": the camera is gone");
  GError* error = nullptr;
  arv_camera_software_trigger(AsCamera(camera_), &error);
  if (const std::string e = TakeError(error); !e.empty())
    return Unavailable(ToString(id_) + ": software trigger: " + e);
  std::lock_guard lock(mutex_);
  if (!unanswered_trigger_since_) unanswered_trigger_since_ = std::chrono::steady_clock::now();
  return Status::Ok();
}

CameraHealth AravisCamera::health() const {
  std::lock_guard lock(mutex_);
  CameraHealth h = health_;
  h.frames_underrun = closed_stream_underruns_ + StreamUnderruns();
  return h;
}

std::vector<AravisDeviceInfo> ListAravisDevices() {
  arv_update_device_list();
  std::vector<AravisDeviceInfo> devices;
  auto text = [](const char* value) { return std::string(value ? value : ""); };
  for (unsigned int i = 0; i < arv_get_n_devices(); ++i) {
    devices.push_back({text(arv_get_device_id(i)), text(arv_get_device_vendor(i)),
                       text(arv_get_device_model(i)), text(arv_get_device_serial_nbr(i)),
                       text(arv_get_device_address(i)), text(arv_get_device_protocol(i))});
  }
  return devices;
}

}  // namespace ensemble::capture
