// Aravis' fake GigE Vision cameras for tests: loopback addresses added (and removed) by the test,
// fake cameras in this process whose pixels are known, and fake camera processes to kill.
#pragma once

#include <sys/types.h>

#include <atomic>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

namespace ensemble::testing {

// Adds 127.0.0.N/8 to `lo` for the lifetime of the object (a fake camera binds an address that
// an interface has). Needs root; ok() says whether it worked.
class LoopbackAddress {
 public:
  explicit LoopbackAddress(std::string address);
  ~LoopbackAddress();
  LoopbackAddress(const LoopbackAddress&) = delete;
  LoopbackAddress& operator=(const LoopbackAddress&) = delete;
  bool ok() const { return ok_; }
  const std::string& address() const { return address_; }

 private:
  std::string address_;
  bool ok_ = false;
  bool added_ = false;
};

// Raises net.core.rmem_max and rmem_default (and restores them): streams get the socket buffer
// they ask for, and have it from their first packet.
class ReceiveBufferLimit {
 public:
  explicit ReceiveBufferLimit(std::int64_t bytes);
  ~ReceiveBufferLimit();

 private:
  std::int64_t previous_ = 0, previous_default_ = 0;
  std::int64_t set_ = 0;
};

// A tmpfs of `size_bytes` mounted at a new directory under `parent` for the lifetime of the
// object (unmounted and removed after): a disk in RAM, whatever room /dev/shm has. Needs root;
// ok() says whether it worked.
class RamDisk {
 public:
  RamDisk(const std::string& parent, std::int64_t size_bytes);
  ~RamDisk();
  RamDisk(const RamDisk&) = delete;
  RamDisk& operator=(const RamDisk&) = delete;
  bool ok() const { return mounted_; }
  const std::string& path() const { return path_; }

 private:
  std::string path_;
  bool mounted_ = false;
};

// The pixels a pattern fake camera sends: every frame starts with its own 64-bit counter, then
// its slot of the wall clock in frame periods (when it was filled), then bytes that depend on the
// camera's seed, the counter and the position. A frame's bytes can thus be checked without a copy.
struct PatternHeader {
  std::uint64_t counter = 0;
  std::uint64_t slot = 0;
};
// Whether `data` is exactly what the camera with `seed` sent; the header when it is.
std::optional<PatternHeader> CheckPattern(const std::uint8_t* data, std::size_t size,
                                          std::uint64_t seed);

// An in-process Aravis fake GigE Vision camera (its own threads) at `address`.
class FakeGigECamera {
 public:
  FakeGigECamera(const std::string& address, const std::string& serial, std::uint64_t seed,
                 double gvsp_lost_ratio = 0.0);
  ~FakeGigECamera();
  bool running() const;

  struct State {
    std::uint64_t seed = 0;
    std::atomic<std::uint64_t> counter{0};
    void* camera = nullptr;  // ArvFakeCamera*
  };

 private:
  void* fake_ = nullptr;  // ArvGvFakeCamera*
  std::unique_ptr<State> state_;
};

// Pattern fake cameras in a child process (`fake_gige_studio`, at real-time priority): cameras
// are hardware of their own, whose frame clocks keep time while the host under test is loaded,
// and which a test can kill. Camera k (from 0) at addresses[k], with seed k + 1; packets lost
// at `lost_ratio`.
class FakeGigEProcess {
 public:
  explicit FakeGigEProcess(std::vector<std::string> addresses, double lost_ratio = 0.0);
  ~FakeGigEProcess();
  bool Start();  // waits until the cameras answer
  void Kill();   // SIGKILL, like a power cut
  pid_t pid() const { return pid_; }

 private:
  std::vector<std::string> argv_;
  std::vector<std::string> addresses_;
  pid_t pid_ = -1;
  int stdin_fd_ = -1;  // the child runs until this closes (fake_gige_studio)
};

bool IsRoot();

}  // namespace ensemble::testing
