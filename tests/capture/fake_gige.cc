#include "tests/capture/fake_gige.h"

#include <arv.h>
#include <signal.h>
#include <sys/mount.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <thread>

namespace ensemble::testing {

namespace {

int Run(const std::string& command) {
  return std::system((command + " >/dev/null 2>&1").c_str());
}

std::uint64_t SplitMix64(std::uint64_t x) {
  x += 0x9e3779b97f4a7c15ULL;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ULL;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebULL;
  return x ^ (x >> 31);
}

constexpr std::size_t kHeaderBytes = 16;

// Word w of the pattern after the header.
std::uint64_t PatternWord(std::uint64_t seed, std::uint64_t counter, std::size_t w) {
  return SplitMix64(seed * 0x100000001b3ULL ^ (counter << 24) ^ w);
}

void FillPattern(std::uint8_t* data, std::size_t size, std::uint64_t seed, PatternHeader header) {
  if (size < kHeaderBytes) return;
  std::memcpy(data, &header.counter, 8);
  std::memcpy(data + 8, &header.slot, 8);
  std::size_t w = 0;
  for (std::size_t at = kHeaderBytes; at < size; at += 8, ++w) {
    const std::uint64_t word = PatternWord(seed, header.counter, w);
    std::memcpy(data + at, &word, std::min<std::size_t>(8, size - at));
  }
}

void FillCallback(ArvBuffer* buffer, void* user, guint32, guint32, ArvPixelFormat) {
  auto* state = static_cast<FakeGigECamera::State*>(user);
  size_t size = 0;
  auto* data = static_cast<std::uint8_t*>(const_cast<void*>(arv_buffer_get_data(buffer, &size)));
  // A buffer being filled reports no size yet: it holds the camera's payload.
  size = arv_fake_camera_get_payload(static_cast<ArvFakeCamera*>(state->camera));
  PatternHeader header;
  header.counter = state->counter.fetch_add(1);
  // The fake's frame times lie on a grid of its period: the slot is the frame's place on it.
  guint32 period_us = 40'000;
  arv_fake_camera_read_register(static_cast<ArvFakeCamera*>(state->camera),
                                ARV_FAKE_CAMERA_REGISTER_ACQUISITION_FRAME_PERIOD_US, &period_us);
  header.slot = static_cast<std::uint64_t>(g_get_real_time() / std::max<guint32>(period_us, 1));
  FillPattern(data, size, state->seed, header);
}

}  // namespace

bool IsRoot() {
  return ::geteuid() == 0;
}

LoopbackAddress::LoopbackAddress(std::string address) : address_(std::move(address)) {
  if (!IsRoot()) return;
  // Left over by a crashed run: still usable.
  const bool present = Run("ip -4 addr show dev lo | grep -qw " + address_) == 0;
  added_ = !present && Run("ip addr add " + address_ + "/8 dev lo") == 0;
  ok_ = present || added_;
}

LoopbackAddress::~LoopbackAddress() {
  if (added_) Run("ip addr del " + address_ + "/8 dev lo");
}

ReceiveBufferLimit::ReceiveBufferLimit(std::int64_t bytes) {
  std::ifstream("/proc/sys/net/core/rmem_max") >> previous_;
  std::ifstream("/proc/sys/net/core/rmem_default") >> previous_default_;
  if (previous_ >= bytes || !IsRoot()) return;
  std::ofstream("/proc/sys/net/core/rmem_max") << bytes;
  std::ofstream("/proc/sys/net/core/rmem_default") << bytes;
  set_ = bytes;
}

ReceiveBufferLimit::~ReceiveBufferLimit() {
  if (set_ == 0) return;
  // Restored unless another test raised it further meanwhile (it restores it then).
  std::int64_t now = 0;
  std::ifstream("/proc/sys/net/core/rmem_max") >> now;
  if (now != set_) return;
  std::ofstream("/proc/sys/net/core/rmem_max") << previous_;
  std::ofstream("/proc/sys/net/core/rmem_default") << previous_default_;
}

RamDisk::RamDisk(const std::string& parent, std::int64_t size_bytes) {
  std::string pattern = parent + "/ensemble-ramdisk-XXXXXX";
  if (::mkdtemp(pattern.data()) == nullptr) return;
  path_ = pattern;
  const std::string options = "size=" + std::to_string(size_bytes) + ",mode=0700";
  mounted_ = ::mount("ensemble-ramdisk", path_.c_str(), "tmpfs", MS_NOSUID | MS_NODEV,
                     options.c_str()) == 0;
}

RamDisk::~RamDisk() {
  if (mounted_) ::umount2(path_.c_str(), MNT_DETACH);
  if (!path_.empty()) ::rmdir(path_.c_str());
}

std::optional<PatternHeader> CheckPattern(const std::uint8_t* data, std::size_t size,
                                          std::uint64_t seed) {
  if (size < kHeaderBytes) return std::nullopt;
  PatternHeader header;
  std::memcpy(&header.counter, data, 8);
  std::memcpy(&header.slot, data + 8, 8);
  std::size_t w = 0;
  for (std::size_t at = kHeaderBytes; at < size; at += 8, ++w) {
    const std::uint64_t word = PatternWord(seed, header.counter, w);
    if (std::memcmp(data + at, &word, std::min<std::size_t>(8, size - at)) != 0)
      return std::nullopt;
  }
  return header;
}

FakeGigECamera::FakeGigECamera(const std::string& address, const std::string& serial,
                               std::uint64_t seed, double gvsp_lost_ratio)
    : state_(std::make_unique<State>()) {
  state_->seed = seed;
  ArvGvFakeCamera* fake = arv_gv_fake_camera_new(address.c_str(), serial.c_str());
  fake_ = fake;
  if (fake == nullptr) return;
  state_->camera = arv_gv_fake_camera_get_fake_camera(fake);
  arv_fake_camera_set_fill_pattern(static_cast<ArvFakeCamera*>(state_->camera), FillCallback,
                                   state_.get());
  if (gvsp_lost_ratio > 0) g_object_set(fake, "gvsp-lost-ratio", gvsp_lost_ratio, nullptr);
}

FakeGigECamera::~FakeGigECamera() {
  if (fake_ != nullptr) g_object_unref(fake_);
}

bool FakeGigECamera::running() const {
  return fake_ != nullptr && arv_gv_fake_camera_is_running(static_cast<ArvGvFakeCamera*>(fake_));
}

FakeGigEProcess::FakeGigEProcess(std::vector<std::string> addresses, double lost_ratio)
    : addresses_(std::move(addresses)) {
  std::string list;
  for (const std::string& a : addresses_) list += (list.empty() ? "" : ",") + a;
  argv_ = {ENSEMBLE_FAKE_GIGE_STUDIO, "--addresses", list, "--lost-ratio",
           std::to_string(lost_ratio)};
}

FakeGigEProcess::~FakeGigEProcess() {
  Kill();
}

bool FakeGigEProcess::Start() {
  Kill();
  int to_child[2];
  if (::pipe(to_child) != 0) return false;
  pid_ = ::fork();
  if (pid_ == 0) {
    ::dup2(to_child[0], STDIN_FILENO);
    ::close(to_child[1]);
    if (std::FILE* null = std::fopen("/dev/null", "w")) ::dup2(::fileno(null), STDOUT_FILENO);
    std::vector<char*> args;
    for (std::string& a : argv_) args.push_back(a.data());
    args.push_back(nullptr);
    ::execvp(args[0], args.data());
    ::_exit(127);
  }
  ::close(to_child[0]);
  stdin_fd_ = to_child[1];
  if (pid_ < 0) return false;
  // Ready once every camera's control socket is bound.
  for (int attempt = 0; attempt < 100; ++attempt) {
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
    if (::waitpid(pid_, nullptr, WNOHANG) == pid_) {
      pid_ = -1;
      return false;
    }
    bool all = true;
    for (const std::string& a : addresses_)
      all = all && Run("ss -uln | grep -q '" + a + ":3956 '") == 0;
    if (all) return true;
  }
  return false;
}

void FakeGigEProcess::Kill() {
  if (stdin_fd_ >= 0) ::close(stdin_fd_);
  stdin_fd_ = -1;
  if (pid_ <= 0) return;
  ::kill(pid_, SIGKILL);
  ::waitpid(pid_, nullptr, 0);
  pid_ = -1;
}

}  // namespace ensemble::testing
