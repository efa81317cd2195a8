// GigE Vision and USB3 Vision cameras through Aravis 0.8.
//
// What a studio of 16 synchronized cameras needs from the transport, set at Start():
// - a socket buffer sized for several frames (the OS default loses packets on every UXGA frame);
// - packet resend on, the largest packet size the link carries, and an inter-packet delay to
//   spread the burst that 16 simultaneously triggered cameras send into one uplink;
// - the packet socket off where it cannot receive (Aravis' AF_PACKET ring, used as root, sees
//   nothing sent over loopback);
// - PTP switched on through GenICam where the camera has it, and the chunk timestamp read where
//   the camera sends one.
// A camera that stops answering (unplugged, powered off, its process killed) is reported by
// NextFrame within `stall_timeout`; Reopen() connects to the same address again.
#pragma once

#include <atomic>
#include <chrono>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "capture/camera.h"

namespace ensemble::capture {

struct AravisOptions {
  // 0: room for four frames. The kernel clamps it to net.core.rmem_max (a warning says so).
  int socket_buffer_bytes = 0;
  bool packet_resend = true;
  int packet_size_bytes = 0;         // 0: the largest the link carries (negotiated)
  std::int64_t packet_delay_ns = 0;  // GevSCPD: spreads a frame's packets over time
  bool enable_ptp = true;            // where the camera has the feature
  // Loopback and fake cameras need the packet socket off; real NICs as root benefit from it.
  bool disable_packet_socket = false;
  // A running camera that sends nothing for this long (or leaves a trigger unanswered this long)
  // is reported gone.
  std::chrono::milliseconds stall_timeout{500};

  Status Validate() const;
};

class AravisCamera final : public Camera {
 public:
  // `address`: an IP address, a device id (`Aravis-Fake-GV01`) or a serial number.
  static Result<std::unique_ptr<AravisCamera>> Open(CameraId id, const std::string& address,
                                                    AravisOptions options = {});
  ~AravisCamera() override;

  CameraId id() const override { return id_; }
  std::string description() const override;
  Status Configure(const CameraSettings& settings) override;
  Status Start() override;
  Status Stop() override;
  bool running() const override { return running_.load(); }
  Result<std::optional<Frame>> NextFrame(std::chrono::milliseconds timeout) override;
  Status SoftwareTrigger() override;
  CameraHealth health() const override;
  Status Reopen() override;

 private:
  AravisCamera() = default;
  Status Connect();
  void Disconnect();
  Status ApplySettings();
  Status ConfigureTransport();
  Frame FrameFromBuffer(void* buffer);
  std::int64_t StreamUnderruns() const;

  CameraId id_;
  std::string address_;
  AravisOptions options_;
  CameraSettings settings_;
  bool configured_ = false;
  std::atomic<bool> running_{false};
  std::string vendor_, model_, serial_;
  bool is_gige_ = false;

  // Aravis objects (ArvCamera*, ArvStream*), owned.
  void* camera_ = nullptr;
  void* stream_ = nullptr;
  std::vector<void*> retired_cameras_;  // ArvCamera* of gone devices, released at destruction
  void* chunk_parser_ = nullptr;        // ArvChunkParser*, where the camera sends ChunkTimestamp
  double timestamp_tick_hz_ = 1e9;
  unsigned long control_lost_handler_ = 0;
  std::atomic<bool> control_lost_{false};  // set by Aravis' heartbeat thread

  // Held by Reopen(); the trigger thread's SoftwareTrigger() does not wait for it.
  std::mutex control_mutex_;
  // Between the camera thread (NextFrame), the trigger thread and health readers.
  mutable std::mutex mutex_;
  std::chrono::steady_clock::time_point last_frame_time_;
  std::optional<std::chrono::steady_clock::time_point> unanswered_trigger_since_;
  std::atomic<bool> gone_{false};
  CameraHealth health_;
  std::int64_t closed_stream_underruns_ = 0;  // of streams already closed
};

// A device Aravis finds on the network or the USB bus.
struct AravisDeviceInfo {
  std::string device_id;  // what `address` may name
  std::string vendor, model, serial;
  std::string address;   // IP address (GigE Vision) or bus path (USB3 Vision)
  std::string protocol;  // "GigEVision", "USB3Vision", "Fake"
};
std::vector<AravisDeviceInfo> ListAravisDevices();

}  // namespace ensemble::capture
