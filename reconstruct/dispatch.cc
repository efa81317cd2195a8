#include "reconstruct/dispatch.h"

#include <sys/eventfd.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <cmath>
#include <condition_variable>
#include <cstring>
#include <deque>
#include <limits>
#include <map>
#include <mutex>
#include <random>
#include <set>
#include <thread>
#include <tuple>

#include <fmt/format.h>

#include "core/checksum.h"
#include "core/log.h"
#include "core/time.h"
#include "core/wire.h"

namespace ensemble::reconstruct {

namespace {

using Json = nlohmann::json;
using Parts = std::vector<zmq::message_t>;

std::shared_ptr<spdlog::logger> Log() {
  return log::Get("reconstruct");
}

constexpr int kMaxStatsDepth = 8;
constexpr std::size_t kMaxNameBytes = 64;
constexpr std::size_t kMaxHostBytes = 253;
constexpr std::size_t kMaxErrorBytes = 1024;
constexpr std::size_t kMaxDeparted = 64;
// A message to the dispatcher has at most 1 identity + 2 control + 1 data parts.
constexpr std::size_t kMaxPartsToDispatcher = 4;
constexpr std::size_t kMaxPartsToWorker = 2 + 2 * kMaxFramesPerJob;

std::int64_t Ms(std::chrono::milliseconds d) {
  return d.count() * kNsPerMs;
}

double MsBetween(std::int64_t from_ns, std::int64_t to_ns) {
  return static_cast<double>(to_ns - from_ns) / kNsPerMs;
}

// ----- small utilities -----------------------------------------------------------------------

// Wakes a thread blocked in zmq::poll from another thread (an eventfd polled beside the socket).
class WakeFd {
 public:
  WakeFd() : fd_(eventfd(0, EFD_NONBLOCK | EFD_CLOEXEC)) {}
  ~WakeFd() {
    if (fd_ >= 0) close(fd_);
  }
  WakeFd(const WakeFd&) = delete;
  WakeFd& operator=(const WakeFd&) = delete;

  bool ok() const { return fd_ >= 0; }
  int fd() const { return fd_; }
  void Notify() const {
    const std::uint64_t one = 1;
    [[maybe_unused]] const ssize_t n = write(fd_, &one, sizeof(one));
  }
  void Drain() const {
    std::uint64_t value;
    [[maybe_unused]] const ssize_t n = read(fd_, &value, sizeof(value));
  }

 private:
  int fd_;
};

bool IsNameChar(char c) {
  return (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '.' ||
         c == '_' || c == '-';
}

bool IsValidName(std::string_view s, std::size_t max_bytes) {
  return !s.empty() && s.size() <= max_bytes && std::all_of(s.begin(), s.end(), IsNameChar);
}

bool IsValidKind(std::string_view s) {
  return !s.empty() && s.size() <= 32 && std::all_of(s.begin(), s.end(), [](char c) {
    return (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '/' || c == '.' || c == '_' ||
           c == '-';
  });
}

// Printable ASCII only (anything else becomes '?'), at most `max_bytes`: for text that goes
// into JSON or a log and came from code or peers we do not control.
std::string Printable(std::string_view s, std::size_t max_bytes) {
  std::string out(s.substr(0, max_bytes));
  for (char& c : out) {
    if (c < 0x20 || c > 0x7e) c = '?';
  }
  return out;
}

bool ValidEndpoint(const std::string& e) {
  return e.rfind("tcp://", 0) == 0 || e.rfind("ipc://", 0) == 0 || e.rfind("inproc://", 0) == 0;
}

int JsonDepth(const Json& j, int limit) {
  if (limit < 0) return 0;
  if (!j.is_structured()) return 0;
  int deepest = 0;
  for (const auto& item : j) deepest = std::max(deepest, JsonDepth(item, limit - 1));
  return deepest + 1;
}

std::uint64_t RandomSession() {
  std::random_device rd;
  std::uint64_t s = 0;
  while (s == 0) s = (std::uint64_t{rd()} << 32) ^ rd();
  return s;
}

std::string HostName() {
  char buffer[256] = {};
  if (gethostname(buffer, sizeof(buffer) - 1) != 0) return "unknown-host";
  std::string host(buffer);
  for (char& c : host) {
    if (!IsNameChar(c)) c = '-';
  }
  if (host.empty()) host = "unknown-host";
  return host.substr(0, kMaxHostBytes);
}

std::span<const std::uint8_t> Bytes(const zmq::message_t& m) {
  return {static_cast<const std::uint8_t*>(m.data()), m.size()};
}

// A message part over bytes owned elsewhere, kept alive by `owner` until ZeroMQ is done with it.
zmq::message_t ZeroCopyPart(std::span<const std::uint8_t> bytes,
                            std::shared_ptr<const void> owner) {
  if (bytes.empty()) return zmq::message_t();
  auto* hint = new std::shared_ptr<const void>(std::move(owner));
  return zmq::message_t(
      const_cast<std::uint8_t*>(bytes.data()), bytes.size(),
      +[](void*, void* h) { delete static_cast<std::shared_ptr<const void>*>(h); }, hint);
}

void AppendControl(Parts* parts, std::string_view subject, const Json& object) {
  const wire::EncodedMessage m = wire::EncodeJson(subject, object);
  parts->emplace_back(m.metadata.data(), m.metadata.size());
  parts->emplace_back(m.payload.data(), m.payload.size());
}

Parts Control(std::string_view subject, Json object) {
  object["v"] = kProtocolVersion;
  Parts parts;
  AppendControl(&parts, subject, object);
  return parts;
}

// Reads one whole message without waiting. False: none is there (or the socket failed). Parts
// beyond `max_parts` are read and dropped, and `*overflow` says so.
bool ReceiveParts(zmq::socket_t& socket, Parts* parts, std::size_t max_parts, bool* overflow) {
  parts->clear();
  *overflow = false;
  try {
    while (true) {
      zmq::message_t part;
      if (!socket.recv(part, zmq::recv_flags::dontwait)) return !parts->empty() || *overflow;
      const bool more = part.more();
      if (parts->size() < max_parts) {
        parts->push_back(std::move(part));
      } else {
        *overflow = true;
      }
      if (!more) return true;
    }
  } catch (const zmq::error_t&) {
    return !parts->empty();
  }
}

enum class Sent { kOk, kFull, kUnreachable };

// Sends without ever blocking; `identity` first when sending on a ROUTER.
Sent SendParts(zmq::socket_t& socket, const std::string* identity, Parts& parts) {
  try {
    if (identity != nullptr) {
      zmq::message_t id(identity->data(), identity->size());
      if (!socket.send(id, zmq::send_flags::dontwait | zmq::send_flags::sndmore))
        return Sent::kFull;
    }
    for (std::size_t i = 0; i < parts.size(); ++i) {
      const auto more = i + 1 < parts.size() ? zmq::send_flags::sndmore : zmq::send_flags::none;
      if (!socket.send(parts[i], zmq::send_flags::dontwait | more)) return Sent::kFull;
    }
  } catch (const zmq::error_t&) {
    return Sent::kUnreachable;  // EHOSTUNREACH on a ROUTER: the peer is gone
  }
  return Sent::kOk;
}

// Polls `socket` and `wake` for input; true when the socket has some. EINTR counts as none.
bool PollIn(zmq::socket_t& socket, const WakeFd& wake, std::int64_t timeout_ns) {
  zmq::pollitem_t items[2] = {{socket.handle(), 0, ZMQ_POLLIN, 0},
                              {nullptr, wake.fd(), ZMQ_POLLIN, 0}};
  const auto timeout = std::chrono::milliseconds(
      std::clamp<std::int64_t>((timeout_ns + kNsPerMs - 1) / kNsPerMs, 0, 1000));
  try {
    zmq::poll(items, 2, timeout);
  } catch (const zmq::error_t&) {
    return false;
  }
  if (items[1].revents & ZMQ_POLLIN) wake.Drain();
  return (items[0].revents & ZMQ_POLLIN) != 0;
}

// ----- JSON fields of untrusted messages ----------------------------------------------------

Result<std::uint64_t> UintField(const Json& o, const char* key, std::uint64_t max) {
  const auto it = o.find(key);
  if (it == o.end()) return InvalidArgument(std::string("no '") + key + "'");
  std::uint64_t value = 0;
  if (it->is_number_unsigned()) {
    value = it->get<std::uint64_t>();
  } else if (it->is_number_integer() && it->get<std::int64_t>() >= 0) {
    value = static_cast<std::uint64_t>(it->get<std::int64_t>());
  } else {
    return InvalidArgument(std::string("'") + key + "' is not a non-negative integer");
  }
  if (value > max) {
    return InvalidArgument(std::string("'") + key + "' = " + std::to_string(value) + " exceeds " +
                           std::to_string(max));
  }
  return value;
}

Result<std::int64_t> TriggerField(const Json& o) {
  ENSEMBLE_ASSIGN_OR_RETURN(
      const std::uint64_t t,
      UintField(o, "trigger_index",
                static_cast<std::uint64_t>(std::numeric_limits<std::int64_t>::max())));
  return static_cast<std::int64_t>(t);
}

Result<std::string> StringField(const Json& o, const char* key, std::size_t max_bytes) {
  const auto it = o.find(key);
  if (it == o.end() || !it->is_string())
    return InvalidArgument(std::string("no string '") + key + "'");
  const auto& s = it->get_ref<const std::string&>();
  if (s.size() > max_bytes)
    return InvalidArgument(std::string("'") + key + "' is longer than " +
                           std::to_string(max_bytes) + " bytes");
  return s;
}

Result<double> MsField(const Json& o, const char* key) {
  const auto it = o.find(key);
  if (it == o.end()) return 0.0;
  if (!it->is_number()) return InvalidArgument(std::string("'") + key + "' is not a number");
  const double v = it->get<double>();
  if (!std::isfinite(v) || v < 0)
    return InvalidArgument(std::string("'") + key + "' is not a finite non-negative number");
  return v;
}

Result<Json> StatsField(const Json& o) {
  const auto it = o.find("stats");
  if (it == o.end()) return Json::object();
  if (!it->is_object()) return InvalidArgument("'stats' is not a JSON object");
  if (JsonDepth(*it, kMaxStatsDepth + 1) > kMaxStatsDepth)
    return InvalidArgument("'stats' is nested deeper than " + std::to_string(kMaxStatsDepth));
  return *it;
}

struct ControlMessage {
  std::string subject;
  Json object;
};

// The control message at parts[0..1] (a wire JSON message of this protocol's version).
Result<ControlMessage> DecodeControl(std::span<const zmq::message_t> parts, std::size_t first) {
  if (parts.size() < first + 2) {
    return InvalidArgument("a " + std::to_string(parts.size() - first) +
                           "-part message; every message starts with a 2-part JSON control");
  }
  ENSEMBLE_ASSIGN_OR_RETURN(wire::JsonMessage m,
                            wire::DecodeJson(Bytes(parts[first]), Bytes(parts[first + 1])));
  auto v = UintField(m.object, "v", 1000);
  if (!v.ok()) return InvalidArgument("'" + m.subject + "': " + v.status().message());
  if (*v != static_cast<std::uint64_t>(kProtocolVersion)) {
    return InvalidArgument("'" + m.subject + "' speaks dispatch protocol " + std::to_string(*v) +
                           ", this build " + std::to_string(kProtocolVersion) +
                           ": run the same Ensemble version on every host");
  }
  return ControlMessage{std::move(m.subject), std::move(m.object)};
}

// The data part of a result-carrying message, checked against the control's bytes and crc32c.
Status CheckDataPart(const Json& o, const zmq::message_t& data, std::size_t max_bytes) {
  ENSEMBLE_ASSIGN_OR_RETURN(const std::uint64_t bytes, UintField(o, "bytes", max_bytes));
  ENSEMBLE_ASSIGN_OR_RETURN(const std::uint64_t crc, UintField(o, "crc32c", 0xffffffffu));
  if (data.size() != bytes) {
    return InvalidArgument("announces " + std::to_string(bytes) + " bytes but its data part has " +
                           std::to_string(data.size()));
  }
  if (Crc32c(Bytes(data)) != crc) return DataLoss("its data part fails its CRC-32C");
  return Status::Ok();
}

Result<JobResult> DecodeResultFields(const Json& o, const zmq::message_t& data,
                                     std::size_t max_bytes) {
  ENSEMBLE_RETURN_IF_ERROR(CheckDataPart(o, data, max_bytes));
  JobResult result;
  ENSEMBLE_ASSIGN_OR_RETURN(result.kind, StringField(o, "kind", 32));
  if (!IsValidKind(result.kind))
    return InvalidArgument("'kind' is not 1..32 characters of [a-z0-9/._-]");
  ENSEMBLE_ASSIGN_OR_RETURN(result.stats, StatsField(o));
  const auto bytes = Bytes(data);
  result.bytes.assign(bytes.begin(), bytes.end());
  return result;
}

StatusCode StatusCodeFromName(std::string_view name) {
  for (int c = static_cast<int>(StatusCode::kInvalidArgument);
       c <= static_cast<int>(StatusCode::kInternal); ++c) {
    if (StatusCodeName(static_cast<StatusCode>(c)) == name) return static_cast<StatusCode>(c);
  }
  return StatusCode::kInternal;
}

// Logs the 1st, 10th, 100th, ... malformed message: they are counted, not each logged.
void LogMalformed(std::string_view who, std::int64_t count, const std::string& reason) {
  std::int64_t n = count;
  while (n % 10 == 0 && n > 1) n /= 10;
  if (n == 1) Log()->warn("{}: dropped a malformed message ({} so far): {}", who, count, reason);
}

// A result or failure, parsed and checked without the dispatcher's state (nor its lock).
struct ParsedResult {
  bool failure = false;
  std::uint64_t session = 0, job = 0;
  std::int64_t trigger = 0;
  Status failure_status;
  JobResult result;
  double compute_ms = 0;
};

Result<ParsedResult> ParseResult(const ControlMessage& c, const Parts& parts, bool failure,
                                 std::size_t max_result_bytes) {
  const std::size_t expected_parts = failure ? 3 : 4;  // identity + control (+ data)
  if (parts.size() != expected_parts) {
    return InvalidArgument(std::to_string(parts.size() - 1) + " parts, expected " +
                           std::to_string(expected_parts - 1));
  }
  ParsedResult r;
  r.failure = failure;
  ENSEMBLE_ASSIGN_OR_RETURN(
      r.session, UintField(c.object, "session", std::numeric_limits<std::uint64_t>::max()));
  ENSEMBLE_ASSIGN_OR_RETURN(r.job,
                            UintField(c.object, "job", std::numeric_limits<std::uint64_t>::max()));
  ENSEMBLE_ASSIGN_OR_RETURN(r.trigger, TriggerField(c.object));
  if (failure) {
    const auto code = StringField(c.object, "code", 64);
    const auto error = StringField(c.object, "error", kMaxErrorBytes);
    if (!code.ok() || !error.ok()) return InvalidArgument("needs 'code' and 'error' strings");
    r.failure_status = Status(StatusCodeFromName(*code), Printable(*error, kMaxErrorBytes));
  } else {
    ENSEMBLE_ASSIGN_OR_RETURN(r.result, DecodeResultFields(c.object, parts[3], max_result_bytes));
    ENSEMBLE_ASSIGN_OR_RETURN(r.compute_ms, MsField(c.object, "compute_ms"));
  }
  return r;
}

}  // namespace

// ----- jobs and results -----------------------------------------------------------------------

Status FrameSetJob::Validate() const {
  const std::string where = "frame set " + ToString(meta.trigger_index) + ": ";
  if (meta.trigger_index.value() < 0) return InvalidArgument(where + "negative trigger index");
  if (frames.empty()) return InvalidArgument(where + "has no frames");
  if (frames.size() > kMaxFramesPerJob) {
    return InvalidArgument(where + std::to_string(frames.size()) + " frames, more than " +
                           std::to_string(kMaxFramesPerJob));
  }
  if (meta.missing.size() > 65536) return InvalidArgument(where + "too many missing cameras");
  std::set<CameraId> cameras;
  for (const Frame& f : frames) {
    if (f.meta.trigger_index != meta.trigger_index) {
      return InvalidArgument(where + ToString(f.meta.camera_id) + "'s frame is of " +
                             ToString(f.meta.trigger_index));
    }
    if (!cameras.insert(f.meta.camera_id).second)
      return InvalidArgument(where + ToString(f.meta.camera_id) + " has two frames");
    if (f.image.empty() || f.image.width_px() > static_cast<int>(wire::kMaxImageSidePx) ||
        f.image.height_px() > static_cast<int>(wire::kMaxImageSidePx)) {
      return InvalidArgument(where + ToString(f.meta.camera_id) +
                             "'s image is empty or larger than the wire format allows");
    }
  }
  return Status::Ok();
}

Status WorkerConfig::Validate() const {
  if (threads < 1 || threads > 256) return InvalidArgument("threads must be 1..256");
  return Status::Ok();
}

std::vector<std::uint8_t> FrameChecksums(const FrameSetJob& job) {
  std::vector<std::uint8_t> out;
  out.reserve(4 * job.frames.size());
  for (const Frame& f : job.frames) {
    const std::uint32_t crc = Crc32c(f.image.bytes());
    for (int i = 0; i < 4; ++i) out.push_back(static_cast<std::uint8_t>(crc >> (8 * i)));
  }
  return out;
}

JobFunction MakeChecksumJobFunction() {
  return [](const FrameSetJob& job) -> Result<JobResult> {
    JobResult r;
    r.kind = "test/crc32c";
    r.bytes = FrameChecksums(job);
    std::int64_t pixels = 0;
    for (const Frame& f : job.frames)
      pixels += std::int64_t{f.image.width_px()} * f.image.height_px();
    r.stats = {{"cameras", job.frames.size()},
               {"missing", job.meta.missing.size()},
               {"pixels", pixels},
               {"trigger_index", job.meta.trigger_index.value()}};
    return r;
  };
}

std::string_view OutcomeStateName(OutcomeState state) {
  switch (state) {
    case OutcomeState::kDone: return "done";
    case OutcomeState::kFailed: return "failed";
    case OutcomeState::kShed: return "shed";
    case OutcomeState::kAbandoned: return "abandoned";
    case OutcomeState::kCancelled: return "cancelled";
  }
  return "unknown";
}

// ----- Dispatcher -----------------------------------------------------------------------------

Status DispatcherOptions::Validate() const {
  if (!ValidEndpoint(endpoint)) {
    return InvalidArgument("dispatcher endpoint '" + endpoint +
                           "' is not tcp://, ipc:// or inproc://");
  }
  if (!publish_endpoint.empty() && !ValidEndpoint(publish_endpoint)) {
    return InvalidArgument("publish endpoint '" + publish_endpoint +
                           "' is not tcp://, ipc:// or inproc://");
  }
  if (publish_endpoint == endpoint) return InvalidArgument("publish endpoint equals the endpoint");
  if (max_queued_jobs < 1) return InvalidArgument("max_queued_jobs must be at least 1");
  if (heartbeat_interval.count() <= 0) return InvalidArgument("heartbeat_interval must be > 0");
  if (heartbeat_timeout <= heartbeat_interval) {
    return InvalidArgument("heartbeat_timeout (" + std::to_string(heartbeat_timeout.count()) +
                           " ms) must exceed heartbeat_interval (" +
                           std::to_string(heartbeat_interval.count()) + " ms)");
  }
  if (job_timeout.count() < 0) return InvalidArgument("job_timeout must be >= 0 (0: none)");
  if (max_attempts < 1) return InvalidArgument("max_attempts must be at least 1");
  if (max_workers < 1) return InvalidArgument("max_workers must be at least 1");
  if (max_result_bytes < 1024) return InvalidArgument("max_result_bytes must be at least 1024");
  return Status::Ok();
}

nlohmann::json ToJson(const DispatcherStats& s) {
  Json workers = Json::array();
  for (const WorkerReport& w : s.workers) {
    workers.push_back({{"name", w.name},
                       {"alive", w.alive},
                       {"in_flight", w.in_flight},
                       {"credit", w.credit},
                       {"dispatched", w.dispatched},
                       {"completed", w.completed},
                       {"failed", w.failed},
                       {"lost", w.lost},
                       {"duplicates", w.duplicates}});
  }
  return {{"submitted", s.submitted},
          {"refused", s.refused},
          {"shed", s.shed},
          {"dispatched", s.dispatched},
          {"redispatched", s.redispatched},
          {"requeued", s.requeued},
          {"returned", s.returned},
          {"completed", s.completed},
          {"failed", s.failed},
          {"abandoned", s.abandoned},
          {"cancelled", s.cancelled},
          {"duplicates", s.duplicates},
          {"stale", s.stale},
          {"malformed", s.malformed},
          {"workers_lost", s.workers_lost},
          {"published", s.published},
          {"publish_dropped", s.publish_dropped},
          {"delivered", s.delivered},
          {"queued", s.queued},
          {"in_flight", s.in_flight},
          {"workers_alive", s.workers_alive},
          {"last_malformed", s.last_malformed},
          {"workers", workers}};
}

struct Dispatcher::Impl {
  struct JobRecord {
    JobId id;
    std::shared_ptr<const FrameSetJob> job;
    bool assigned = false;
    std::string worker;  // identity, while assigned
    std::int64_t submitted_ns = 0;
    std::int64_t assigned_ns = 0;
    int attempts = 0;  // dispatches
    int losses = 0;    // dispatches lost (worker gone, job_timeout)
  };
  struct WorkerRecord {
    WorkerReport report;
    std::int64_t last_seen_ns = 0;
    std::set<std::uint64_t> jobs;
    bool in_ready = false;
  };

  DispatcherOptions options;
  std::unique_ptr<zmq::context_t> own_context;
  zmq::context_t* context = nullptr;
  std::optional<zmq::socket_t> router;  // the socket thread's
  std::optional<zmq::socket_t> pub;     // the delivery thread's
  WakeFd wake;
  std::uint64_t session = 0;

  mutable std::mutex mu;
  std::condition_variable delivery_cv, idle_cv;
  bool accepting = false;
  bool stop_requested = false;
  bool socket_done = false;
  std::uint64_t next_job = 1;
  std::map<std::uint64_t, JobRecord> jobs;  // outstanding: queued or assigned
  std::deque<std::uint64_t> queue;          // unassigned, front first
  std::set<std::int64_t> outstanding_triggers;
  std::multimap<std::int64_t, JobOutcome> held;  // DeliveryOrder::kTriggerIndex
  std::deque<JobOutcome> to_deliver;
  std::map<std::string, WorkerRecord> workers;  // by ZeroMQ routing id
  std::deque<std::string> ready;                // workers with credit, least recently served first
  std::deque<std::pair<std::string, WorkerReport>> departed;  // routing id, last report
  DispatcherStats counters;
  std::int64_t next_heartbeat_ns = 0;

  std::thread socket_thread, delivery_thread;

  // Everything below runs on the socket thread with `mu` held, unless said otherwise.
  void SocketLoop();
  void DeliveryLoop();               // the delivery thread, without `mu`
  void HandleMessage(Parts& parts);  // takes `mu` itself, after parsing
  void HandleReady(const std::string& id, const Json& o, std::int64_t now);
  void HandleResult(const std::string& id, ParsedResult& r, std::int64_t now);
  void HandleReturn(const std::string& id, const Json& o);
  void Malformed(std::string reason);
  Sent Send(const std::string& id, Parts& parts);
  void Reply(const std::string& id, std::string_view subject, Json object);
  void Dispatch(std::int64_t now);
  void Timers(std::int64_t now);
  void LoseWorker(const std::string& id, std::string_view why, bool counts_as_loss);
  void Requeue(JobRecord& job, bool counts_as_loss);
  void Finish(std::uint64_t job_id, OutcomeState state, Status status, JobResult result,
              std::string worker, double compute_ms);
  void Release(JobOutcome&& outcome);
  Parts EncodeJob(const JobRecord& job) const;
  void Publish(const JobOutcome& o);  // the delivery thread
};

void Dispatcher::Impl::Malformed(std::string reason) {
  ++counters.malformed;
  counters.last_malformed = reason;
  LogMalformed("dispatcher", counters.malformed, reason);
}

Sent Dispatcher::Impl::Send(const std::string& id, Parts& parts) {
  return SendParts(*router, &id, parts);
}

void Dispatcher::Impl::Reply(const std::string& id, std::string_view subject, Json object) {
  Parts parts = Control(subject, std::move(object));
  if (Send(id, parts) == Sent::kUnreachable)
    LoseWorker(id, "is gone (its connection closed)", true);
}

Parts Dispatcher::Impl::EncodeJob(const JobRecord& rec) const {
  const FrameSetJob& job = *rec.job;
  Json missing = Json::array();
  for (CameraId c : job.meta.missing) missing.push_back(c.value());
  Parts parts = Control("recon.job", {{"session", session},
                                      {"job", rec.id.value()},
                                      {"trigger_index", job.meta.trigger_index.value()},
                                      {"frames", job.frames.size()},
                                      {"missing", missing},
                                      {"attempt", rec.attempts + 1}});
  for (const Frame& f : job.frames) {
    const std::vector<std::uint8_t> meta = wire::EncodeFrameMetadata(f);
    parts.emplace_back(meta.data(), meta.size());
    parts.push_back(ZeroCopyPart(f.image.bytes(), rec.job));  // the pixels are not copied
  }
  return parts;
}

void Dispatcher::Impl::Release(JobOutcome&& outcome) {
  if (options.order == DeliveryOrder::kCompletion) {
    to_deliver.push_back(std::move(outcome));
  } else {
    held.emplace(outcome.trigger_index.value(), std::move(outcome));
    while (!held.empty() &&
           (outstanding_triggers.empty() || held.begin()->first < *outstanding_triggers.begin())) {
      to_deliver.push_back(std::move(held.begin()->second));
      held.erase(held.begin());
    }
  }
  delivery_cv.notify_one();
}

void Dispatcher::Impl::Finish(std::uint64_t job_id, OutcomeState state, Status status,
                              JobResult result, std::string worker, double compute_ms) {
  auto it = jobs.find(job_id);
  ENSEMBLE_CHECK(it != jobs.end(), "finishing a job that is not outstanding");
  JobRecord rec = std::move(it->second);
  jobs.erase(it);
  if (rec.assigned) {
    if (auto w = workers.find(rec.worker); w != workers.end()) w->second.jobs.erase(job_id);
  } else if (auto q = std::find(queue.begin(), queue.end(), job_id); q != queue.end()) {
    queue.erase(q);
  }
  outstanding_triggers.erase(rec.job->meta.trigger_index.value());
  switch (state) {
    case OutcomeState::kDone: ++counters.completed; break;
    case OutcomeState::kFailed: ++counters.failed; break;
    case OutcomeState::kShed: ++counters.shed; break;
    case OutcomeState::kAbandoned: ++counters.abandoned; break;
    case OutcomeState::kCancelled: ++counters.cancelled; break;
  }
  JobOutcome o;
  o.job = rec.id;
  o.trigger_index = rec.job->meta.trigger_index;
  o.state = state;
  o.status = std::move(status);
  o.result = std::move(result);
  o.worker = std::move(worker);
  o.attempts = rec.attempts;
  o.compute_ms = compute_ms;
  o.latency_ms = MsBetween(rec.submitted_ns, MonotonicNowNs());
  Release(std::move(o));
}

void Dispatcher::Impl::Requeue(JobRecord& job, bool counts_as_loss) {
  job.assigned = false;
  job.worker.clear();
  if (counts_as_loss) {
    ++job.losses;
    if (job.losses >= options.max_attempts) {
      Log()->warn("{} ({}) abandoned: lost with its worker {} times", ToString(job.id),
                  ToString(job.job->meta.trigger_index), job.losses);
      Finish(job.id.value(), OutcomeState::kAbandoned,
             Unavailable("abandoned: its worker was lost " + std::to_string(job.losses) +
                         " times (max_attempts)"),
             {}, "", 0);
      return;
    }
    ++counters.requeued;
  }
  queue.push_front(job.id.value());
}

void Dispatcher::Impl::LoseWorker(const std::string& id, std::string_view why,
                                  bool counts_as_loss) {
  auto it = workers.find(id);
  if (it == workers.end()) return;
  WorkerRecord w = std::move(it->second);
  workers.erase(it);
  if (counts_as_loss) ++counters.workers_lost;
  // Oldest job ends up in front.
  for (auto j = w.jobs.rbegin(); j != w.jobs.rend(); ++j) {
    auto rec = jobs.find(*j);
    if (rec == jobs.end()) continue;
    ++w.report.lost;
    Requeue(rec->second, true);
  }
  if (counts_as_loss || !w.jobs.empty()) {
    Log()->info("worker {} {}: {} job(s) back in the queue", w.report.name, why, w.jobs.size());
  }
  w.report.alive = false;
  w.report.in_flight = 0;
  w.report.credit = 0;
  departed.emplace_back(id, w.report);
  if (departed.size() > kMaxDeparted) departed.pop_front();
}

void Dispatcher::Impl::HandleReady(const std::string& id, const Json& o, std::int64_t now) {
  const auto credit = UintField(o, "credit", kMaxWorkerCredit);
  if (!credit.ok()) return Malformed("recon.ready: " + credit.status().message());
  auto it = workers.find(id);
  if (it == workers.end()) {
    const auto w = o.find("worker");
    if (w == o.end() || !w->is_object()) return Malformed("recon.ready: no 'worker' object");
    const auto name = StringField(*w, "name", kMaxNameBytes);
    const auto host = StringField(*w, "host", kMaxHostBytes);
    const auto pid = UintField(*w, "pid", std::numeric_limits<std::int32_t>::max());
    if (!name.ok() || !host.ok() || !pid.ok() || !IsValidName(*name, kMaxNameBytes) ||
        !IsValidName(*host, kMaxHostBytes)) {
      return Malformed("recon.ready: 'worker' needs a name and host of [A-Za-z0-9._-] and a pid");
    }
    if (workers.size() >= options.max_workers) {
      return Malformed("recon.ready: already " + std::to_string(workers.size()) +
                       " workers (max_workers)");
    }
    WorkerRecord rec;
    rec.report.name = *name + "@" + *host + ":" + std::to_string(*pid);
    rec.report.alive = true;
    it = workers.emplace(id, std::move(rec)).first;
    Log()->info("worker {} joined", it->second.report.name);
    Reply(id, "recon.heartbeat", Json::object());  // at once: the worker knows it is heard
    it = workers.find(id);
    if (it == workers.end()) return;
  }
  WorkerRecord& w = it->second;
  w.last_seen_ns = now;
  w.report.credit = std::min(kMaxWorkerCredit, w.report.credit + static_cast<int>(*credit));
  if (w.report.credit > 0 && !w.in_ready) {
    ready.push_back(id);
    w.in_ready = true;
  }
}

void Dispatcher::Impl::HandleResult(const std::string& id, ParsedResult& r, std::int64_t now) {
  const std::string what = r.failure ? "recon.failed" : "recon.result";
  const bool failure = r.failure;
  auto sender = workers.find(id);
  if (sender != workers.end()) sender->second.last_seen_ns = now;
  auto ack = [&] { Reply(id, "recon.ack", {{"session", r.session}, {"job", r.job}}); };
  if (r.session != session) {
    ++counters.stale;  // a result for a dispatcher that is no more
    return ack();
  }
  if (r.job == 0 || r.job >= next_job) {
    return Malformed(what + ": " + ToString(JobId(r.job)) + " was never dispatched");
  }
  auto job = jobs.find(r.job);
  if (job == jobs.end()) {
    ++counters.duplicates;  // finished already: the first result won
    if (sender != workers.end()) ++sender->second.report.duplicates;
    for (auto& [departed_id, report] : departed) {
      if (departed_id == id) ++report.duplicates;
    }
    return ack();
  }
  if (job->second.job->meta.trigger_index.value() != r.trigger) {
    return Malformed(what + ": " + ToString(JobId(r.job)) + " is of " +
                     ToString(job->second.job->meta.trigger_index) + ", not " +
                     ToString(TriggerIndex(r.trigger)));
  }
  // A worker presumed dead may answer late and still be the first: its result is taken.
  std::string worker_name = "an unregistered worker";
  if (sender != workers.end()) {
    worker_name = sender->second.report.name;
    ++(failure ? sender->second.report.failed : sender->second.report.completed);
  } else {
    for (auto& [departed_id, report] : departed) {
      if (departed_id != id) continue;
      worker_name = report.name;
      ++(failure ? report.failed : report.completed);
    }
  }
  if (failure) {
    Finish(r.job, OutcomeState::kFailed, std::move(r.failure_status), {}, worker_name, 0);
  } else {
    Finish(r.job, OutcomeState::kDone, Status::Ok(), std::move(r.result), worker_name,
           r.compute_ms);
  }
  ack();
}

void Dispatcher::Impl::HandleReturn(const std::string& id, const Json& o) {
  const auto session_id = UintField(o, "session", std::numeric_limits<std::uint64_t>::max());
  const auto job_id = UintField(o, "job", std::numeric_limits<std::uint64_t>::max());
  if (!session_id.ok() || !job_id.ok()) return Malformed("recon.return: needs session and job");
  if (*session_id != session) return;
  auto job = jobs.find(*job_id);
  if (job == jobs.end() || !job->second.assigned || job->second.worker != id) return;
  if (auto w = workers.find(id); w != workers.end()) w->second.jobs.erase(*job_id);
  ++counters.returned;
  Requeue(job->second, false);
}

void Dispatcher::Impl::HandleMessage(Parts& parts) {
  // Parsing and checking (JSON, CRC, copying a result) happen before the lock is taken: Submit()
  // must never wait long for it.
  if (parts.size() < 3) {
    std::lock_guard lock(mu);
    return Malformed("a " + std::to_string(parts.size() - 1) +
                     "-part message; every message starts with a 2-part JSON control");
  }
  const std::string id(static_cast<const char*>(parts[0].data()), parts[0].size());
  auto control = DecodeControl(parts, 1);
  if (!control.ok()) {
    std::lock_guard lock(mu);
    return Malformed(control.status().message());
  }
  const std::string& subject = control->subject;
  if (subject == "recon.result" || subject == "recon.failed") {
    auto parsed = ParseResult(*control, parts, subject == "recon.failed", options.max_result_bytes);
    std::lock_guard lock(mu);
    if (!parsed.ok()) return Malformed(subject + ": " + parsed.status().message());
    return HandleResult(id, *parsed, MonotonicNowNs());
  }
  std::lock_guard lock(mu);
  const std::int64_t now = MonotonicNowNs();
  const bool known = workers.count(id) > 0;
  if (subject == "recon.ready") {
    if (parts.size() != 3) return Malformed("recon.ready with data parts");
    return HandleReady(id, control->object, now);
  }
  if (subject == "recon.heartbeat" || subject == "recon.return" || subject == "recon.bye") {
    if (parts.size() != 3) return Malformed(subject + " with data parts");
    if (!known) {
      // Presumed dead, or from before a restart: it must register again.
      if (subject != "recon.bye")
        Reply(id, "recon.reset", {{"reason", "this dispatcher does not know the worker"}});
      return;
    }
    workers[id].last_seen_ns = now;
    if (subject == "recon.return") return HandleReturn(id, control->object);
    if (subject == "recon.bye") return LoseWorker(id, "left", false);
    return;
  }
  Malformed("unknown message '" + subject + "'");
}

void Dispatcher::Impl::Dispatch(std::int64_t now) {
  while (!queue.empty() && !ready.empty()) {
    const std::string id = ready.front();
    ready.pop_front();
    auto w = workers.find(id);
    if (w == workers.end()) continue;
    w->second.in_ready = false;
    if (w->second.report.credit <= 0) continue;
    JobRecord& job = jobs.at(queue.front());
    Parts parts = EncodeJob(job);
    const Sent sent = Send(id, parts);
    if (sent == Sent::kUnreachable) {
      LoseWorker(id, "is gone (its connection closed)", true);
      continue;
    }
    if (sent == Sent::kFull) continue;  // not reading: it is offered work again next heartbeat
    queue.pop_front();
    if (job.attempts > 0) ++counters.redispatched;
    ++job.attempts;
    ++counters.dispatched;
    job.assigned = true;
    job.worker = id;
    job.assigned_ns = now;
    w->second.jobs.insert(job.id.value());
    --w->second.report.credit;
    ++w->second.report.dispatched;
    if (w->second.report.credit > 0) {
      ready.push_back(id);
      w->second.in_ready = true;
    }
  }
}

void Dispatcher::Impl::Timers(std::int64_t now) {
  // Silent workers.
  std::vector<std::string> silent;
  for (const auto& [id, w] : workers) {
    if (now - w.last_seen_ns > Ms(options.heartbeat_timeout)) silent.push_back(id);
  }
  for (const std::string& id : silent) {
    LoseWorker(id,
               "went silent (no heartbeat for " +
                   std::to_string(options.heartbeat_timeout.count()) + " ms)",
               true);
  }
  // Jobs held too long by live workers.
  if (options.job_timeout.count() > 0) {
    std::vector<std::uint64_t> late;
    for (const auto& [id, job] : jobs) {
      if (job.assigned && now - job.assigned_ns > Ms(options.job_timeout)) late.push_back(id);
    }
    for (std::uint64_t id : late) {
      JobRecord& job = jobs.at(id);
      if (auto w = workers.find(job.worker); w != workers.end()) {
        w->second.jobs.erase(id);
        ++w->second.report.lost;
      }
      Requeue(job, true);
    }
  }
  // Heartbeats; a worker whose connection is gone is lost at once.
  if (now >= next_heartbeat_ns) {
    next_heartbeat_ns = now + Ms(options.heartbeat_interval);
    std::vector<std::string> ids;
    for (auto& [id, w] : workers) {
      ids.push_back(id);
      if (w.report.credit > 0 && !w.in_ready) {  // offered work again after a full queue
        ready.push_back(id);
        w.in_ready = true;
      }
    }
    for (const std::string& id : ids) Reply(id, "recon.heartbeat", Json::object());
  }
}

void Dispatcher::Impl::SocketLoop() {
  Parts parts;
  next_heartbeat_ns = MonotonicNowNs();
  while (true) {
    std::int64_t timeout_ns;
    {
      std::lock_guard lock(mu);
      if (stop_requested) break;
      timeout_ns = std::min<std::int64_t>(next_heartbeat_ns - MonotonicNowNs(),
                                          Ms(options.heartbeat_timeout) / 4);
    }
    if (PollIn(*router, wake, std::max<std::int64_t>(timeout_ns, 0))) {
      bool overflow = false;
      for (int n = 0; n < 1000 && ReceiveParts(*router, &parts, kMaxPartsToDispatcher, &overflow);
           ++n) {
        if (overflow) {
          std::lock_guard lock(mu);
          Malformed("a message of more than " + std::to_string(kMaxPartsToDispatcher - 1) +
                    " parts");
        } else {
          HandleMessage(parts);
        }
      }
    }
    std::lock_guard lock(mu);
    const std::int64_t now = MonotonicNowNs();
    Timers(now);
    Dispatch(now);
  }
  std::lock_guard lock(mu);
  while (!jobs.empty()) {
    Finish(jobs.begin()->first, OutcomeState::kCancelled,
           Status(StatusCode::kCancelled, "the dispatcher stopped first"), {}, "", 0);
  }
  while (!held.empty()) {
    to_deliver.push_back(std::move(held.begin()->second));
    held.erase(held.begin());
  }
  socket_done = true;
  delivery_cv.notify_all();
}

void Dispatcher::Impl::Publish(const JobOutcome& o) {
  Parts parts = Control("recon.output", {{"job", o.job.value()},
                                         {"trigger_index", o.trigger_index.value()},
                                         {"worker", o.worker},
                                         {"kind", o.result.kind},
                                         {"bytes", o.result.bytes.size()},
                                         {"crc32c", Crc32c(o.result.bytes)},
                                         {"stats", o.result.stats},
                                         {"attempts", o.attempts},
                                         {"compute_ms", o.compute_ms},
                                         {"latency_ms", o.latency_ms}});
  parts.emplace_back(o.result.bytes.data(), o.result.bytes.size());
  const Sent sent = SendParts(*pub, nullptr, parts);
  std::lock_guard lock(mu);
  ++(sent == Sent::kOk ? counters.published : counters.publish_dropped);
}

void Dispatcher::Impl::DeliveryLoop() {
  while (true) {
    JobOutcome o;
    {
      std::unique_lock lock(mu);
      delivery_cv.wait(lock, [&] { return !to_deliver.empty() || socket_done; });
      if (to_deliver.empty()) break;
      o = std::move(to_deliver.front());
      to_deliver.pop_front();
    }
    if (pub && o.state == OutcomeState::kDone) Publish(o);
    if (options.on_outcome) {
      try {
        options.on_outcome(std::move(o));
      } catch (const std::exception& e) {
        Log()->error("the outcome callback threw: {}", e.what());
      }
    }
    std::lock_guard lock(mu);
    ++counters.delivered;
    idle_cv.notify_all();
  }
}

Result<std::unique_ptr<Dispatcher>> Dispatcher::Start(DispatcherOptions options,
                                                      zmq::context_t* context) {
  ENSEMBLE_RETURN_IF_ERROR(options.Validate());
  auto impl = std::make_unique<Impl>();
  if (!impl->wake.ok()) return IoError(std::string("eventfd: ") + std::strerror(errno));
  impl->options = std::move(options);
  if (context == nullptr) {
    impl->own_context = std::make_unique<zmq::context_t>(1);
    context = impl->own_context.get();
  }
  impl->context = context;
  impl->session = RandomSession();
  auto d = std::unique_ptr<Dispatcher>(new Dispatcher());
  const DispatcherOptions& o = impl->options;
  try {
    impl->router.emplace(*context, zmq::socket_type::router);
    impl->router->set(zmq::sockopt::linger, 0);
    impl->router->set(zmq::sockopt::router_mandatory, 1);
    impl->router->set(zmq::sockopt::maxmsgsize, static_cast<std::int64_t>(o.max_result_bytes));
    impl->router->set(zmq::sockopt::sndhwm, 10000);
    impl->router->set(zmq::sockopt::rcvhwm, 10000);
    impl->router->bind(o.endpoint);
    d->endpoint_ = impl->router->get(zmq::sockopt::last_endpoint);
  } catch (const zmq::error_t& e) {
    return Unavailable("cannot bind the dispatcher endpoint '" + o.endpoint + "': " + e.what() +
                       " (is another dispatcher running there?)");
  }
  if (!o.publish_endpoint.empty()) {
    try {
      impl->pub.emplace(*context, zmq::socket_type::pub);
      impl->pub->set(zmq::sockopt::linger, 0);
      impl->pub->set(zmq::sockopt::sndhwm, 100);
      impl->pub->set(zmq::sockopt::xpub_nodrop, 1);  // a full subscriber is counted, not silent
      impl->pub->bind(o.publish_endpoint);
      d->publish_endpoint_ = impl->pub->get(zmq::sockopt::last_endpoint);
    } catch (const zmq::error_t& e) {
      return Unavailable("cannot bind the publish endpoint '" + o.publish_endpoint +
                         "': " + e.what());
    }
  }
  d->session_ = impl->session;
  impl->accepting = true;
  Impl* p = impl.get();
  impl->socket_thread = std::thread([p] { p->SocketLoop(); });
  impl->delivery_thread = std::thread([p] { p->DeliveryLoop(); });
  d->impl_ = std::move(impl);
  Log()->info("dispatcher on {} (session {:016x}){}", d->endpoint_, d->session_,
              d->publish_endpoint_.empty() ? "" : ", results on " + d->publish_endpoint_);
  return d;
}

Dispatcher::~Dispatcher() {
  Stop();
}

Result<JobId> Dispatcher::Submit(FrameSetJob job) {
  ENSEMBLE_RETURN_IF_ERROR(job.Validate());
  Impl& m = *impl_;
  std::unique_lock lock(m.mu);
  if (!m.accepting) return FailedPrecondition("the dispatcher is stopped");
  const std::int64_t trigger = job.meta.trigger_index.value();
  if (m.outstanding_triggers.count(trigger) > 0) {
    return Status(StatusCode::kAlreadyExists,
                  "a job of " + ToString(job.meta.trigger_index) + " is still outstanding");
  }
  if (m.queue.size() >= m.options.max_queued_jobs) {
    if (m.options.when_full == QueueFullPolicy::kRefuse) {
      ++m.counters.refused;
      return Unavailable("the reconstruction queue is full (" + std::to_string(m.queue.size()) +
                         " frame sets wait for a worker): start more workers");
    }
    while (m.queue.size() >= m.options.max_queued_jobs) {
      m.Finish(m.queue.front(), OutcomeState::kShed,
               Unavailable("shed: the queue was full and no worker took it in time"), {}, "", 0);
    }
  }
  const JobId id(m.next_job++);
  Impl::JobRecord rec;
  rec.id = id;
  rec.job = std::make_shared<const FrameSetJob>(std::move(job));
  rec.submitted_ns = MonotonicNowNs();
  m.jobs.emplace(id.value(), std::move(rec));
  m.queue.push_back(id.value());
  m.outstanding_triggers.insert(trigger);
  ++m.counters.submitted;
  lock.unlock();
  m.wake.Notify();
  return id;
}

bool Dispatcher::WaitUntilIdle(std::chrono::milliseconds timeout) {
  Impl& m = *impl_;
  std::unique_lock lock(m.mu);
  return m.idle_cv.wait_for(lock, timeout,
                            [&] { return m.counters.delivered == m.counters.submitted; });
}

void Dispatcher::Stop() {
  if (!impl_) return;
  Impl& m = *impl_;
  {
    std::lock_guard lock(m.mu);
    m.accepting = false;
    m.stop_requested = true;
  }
  m.wake.Notify();
  if (m.socket_thread.joinable()) m.socket_thread.join();
  if (m.delivery_thread.joinable()) m.delivery_thread.join();
  if (m.router) {
    m.router->close();
    m.router.reset();
  }
  if (m.pub) {
    m.pub->close();
    m.pub.reset();
  }
}

DispatcherStats Dispatcher::stats() const {
  const Impl& m = *impl_;
  std::lock_guard lock(m.mu);
  DispatcherStats s = m.counters;
  s.queued = m.queue.size();
  s.in_flight = m.jobs.size() - m.queue.size();
  s.workers_alive = m.workers.size();
  for (const auto& [id, w] : m.workers) {
    WorkerReport r = w.report;
    r.in_flight = static_cast<int>(w.jobs.size());
    s.workers.push_back(r);
  }
  for (auto d = m.departed.rbegin(); d != m.departed.rend(); ++d) s.workers.push_back(d->second);
  return s;
}

Result<PublishedOutput> DecodePublishedOutput(std::span<const zmq::message_t> parts) {
  if (parts.size() != 3) {
    return InvalidArgument("a recon.output message has 3 parts, this one " +
                           std::to_string(parts.size()));
  }
  ENSEMBLE_ASSIGN_OR_RETURN(ControlMessage c, DecodeControl(parts, 0));
  if (c.subject != "recon.output")
    return InvalidArgument("expected 'recon.output', got '" + c.subject + "'");
  PublishedOutput out;
  ENSEMBLE_ASSIGN_OR_RETURN(const std::uint64_t job,
                            UintField(c.object, "job", std::numeric_limits<std::uint64_t>::max()));
  out.job = JobId(job);
  ENSEMBLE_ASSIGN_OR_RETURN(const std::int64_t trigger, TriggerField(c.object));
  out.trigger_index = TriggerIndex(trigger);
  ENSEMBLE_ASSIGN_OR_RETURN(out.worker, StringField(c.object, "worker", 2 * kMaxHostBytes));
  ENSEMBLE_ASSIGN_OR_RETURN(
      out.result,
      DecodeResultFields(c.object, parts[2], std::numeric_limits<std::uint32_t>::max()));
  ENSEMBLE_ASSIGN_OR_RETURN(const std::uint64_t attempts, UintField(c.object, "attempts", 1000000));
  out.attempts = static_cast<int>(attempts);
  ENSEMBLE_ASSIGN_OR_RETURN(out.compute_ms, MsField(c.object, "compute_ms"));
  ENSEMBLE_ASSIGN_OR_RETURN(out.latency_ms, MsField(c.object, "latency_ms"));
  return out;
}

// ----- Worker ---------------------------------------------------------------------------------

Status WorkerOptions::Validate() const {
  if (!ValidEndpoint(endpoint)) {
    return InvalidArgument("worker endpoint '" + endpoint + "' is not tcp://, ipc:// or inproc://");
  }
  if (!IsValidName(name, kMaxNameBytes))
    return InvalidArgument("worker name '" + Printable(name, 80) +
                           "' must be 1..64 characters of [A-Za-z0-9._-]");
  if (prefetch < 0 || prefetch >= kMaxWorkerCredit)
    return InvalidArgument("prefetch must be 0.." + std::to_string(kMaxWorkerCredit - 1));
  if (heartbeat_interval.count() <= 0) return InvalidArgument("heartbeat_interval must be > 0");
  if (dispatcher_timeout.count() <= 0) return InvalidArgument("dispatcher_timeout must be > 0");
  if (ack_timeout.count() <= 0) return InvalidArgument("ack_timeout must be > 0");
  if (drain_timeout.count() < 0) return InvalidArgument("drain_timeout must be >= 0");
  if (max_job_bytes < 1024) return InvalidArgument("max_job_bytes must be at least 1024");
  return Status::Ok();
}

struct Worker::Impl {
  struct JobKey {
    std::uint64_t session = 0;
    std::uint64_t job = 0;
    std::int64_t trigger = 0;
    friend auto operator<=>(const JobKey& a, const JobKey& b) {
      return std::tie(a.session, a.job) <=> std::tie(b.session, b.job);
    }
    friend bool operator==(const JobKey& a, const JobKey& b) {
      return a.session == b.session && a.job == b.job;
    }
  };
  struct Todo {
    JobKey key;
    FrameSetJob job;
  };
  struct Finished {
    JobKey key;
    Result<JobResult> result;
    double compute_ms = 0;
  };
  struct Unacked {
    Parts control;                                          // a template: copied for every send
    std::shared_ptr<const std::vector<std::uint8_t>> data;  // null for recon.failed
    bool failure = false;
    std::int64_t resend_ns = 0;
  };

  WorkerOptions options;
  JobFunction fn;
  std::unique_ptr<zmq::context_t> own_context;
  zmq::context_t* context = nullptr;
  std::string display_name, host;
  std::int64_t pid = 0;
  int capacity = 1;
  WakeFd wake;
  std::atomic<bool> stop_requested{false};

  mutable std::mutex mu;  // what the compute thread shares
  std::condition_variable cv;
  std::deque<Todo> todo;
  std::optional<JobKey> computing;
  std::deque<Finished> finished;
  bool compute_stop = false;
  WorkerStats stats;

  // The socket thread's own.
  std::optional<zmq::socket_t> socket;
  std::int64_t connected_ns = 0;   // when this socket was made
  std::int64_t last_heard_ns = 0;  // 0: nothing heard on this socket yet
  std::int64_t silent_since_ns = 0;
  bool heard = false;
  bool draining = false;
  std::map<JobKey, Unacked> unacked;

  std::thread socket_thread, compute_thread;

  void SocketLoop();
  void ComputeLoop();
  bool Connect(std::int64_t now);
  void Reconnect(std::int64_t now, const std::string& why);
  void SendControl(std::string_view subject, Json object);
  // READY with `credit` more jobs; with none only when `even_if_none` (to register, busy).
  void SendReady(int credit, bool even_if_none = false);
  void SendUnacked(const JobKey& key, Unacked& u, std::int64_t now);
  void HandleMessage(Parts& parts, std::int64_t now);
  void HandleJob(const ControlMessage& c, Parts& parts);
  void Malformed(std::string reason);
  int Held() const;  // with `mu`
  void SetState(std::string state);
};

void Worker::Impl::Malformed(std::string reason) {
  std::lock_guard lock(mu);
  ++stats.malformed;
  stats.last_malformed = reason;
  LogMalformed("worker " + display_name, stats.malformed, reason);
}

void Worker::Impl::SetState(std::string state) {
  std::lock_guard lock(mu);
  stats.state = std::move(state);
}

int Worker::Impl::Held() const {
  return static_cast<int>(todo.size()) + (computing ? 1 : 0);
}

void Worker::Impl::SendControl(std::string_view subject, Json object) {
  if (!socket) return;
  Parts parts = Control(subject, std::move(object));
  SendParts(*socket, nullptr, parts);  // best effort: heartbeats and READY are sent again
}

void Worker::Impl::SendReady(int credit, bool even_if_none) {
  if ((credit <= 0 && !even_if_none) || draining) return;
  SendControl("recon.ready", {{"worker", {{"name", options.name}, {"host", host}, {"pid", pid}}},
                              {"credit", credit}});
}

void Worker::Impl::SendUnacked(const JobKey& key, Unacked& u, std::int64_t now) {
  u.resend_ns = now + Ms(options.ack_timeout);
  if (!socket) return;
  Parts parts;
  for (const zmq::message_t& p : u.control) parts.emplace_back(p.data(), p.size());
  if (u.data) parts.push_back(ZeroCopyPart(*u.data, u.data));
  if (SendParts(*socket, nullptr, parts) == Sent::kOk) {
    std::lock_guard lock(mu);
    ++stats.results_sent;
  }
}

bool Worker::Impl::Connect(std::int64_t now) {
  connected_ns = now;
  heard = false;
  try {
    socket.emplace(*context, zmq::socket_type::dealer);
    socket->set(zmq::sockopt::linger, 0);
    socket->set(zmq::sockopt::maxmsgsize, static_cast<std::int64_t>(options.max_job_bytes));
    socket->set(zmq::sockopt::sndhwm, 1000);
    socket->set(zmq::sockopt::rcvhwm, 1000);
    socket->connect(options.endpoint);
  } catch (const zmq::error_t& e) {
    socket.reset();
    SetState("cannot connect to " + options.endpoint + ": " + e.what());
    return false;
  }
  int credit;
  {
    std::lock_guard lock(mu);
    credit = capacity - Held();
  }
  SendReady(credit, /*even_if_none=*/true);  // a busy worker registers too (and is heartbeaten)
  for (auto& [key, u] : unacked) SendUnacked(key, u, now);
  return true;
}

void Worker::Impl::Reconnect(std::int64_t now, const std::string& why) {
  {
    std::lock_guard lock(mu);
    ++stats.reconnects;
    stats.dropped += static_cast<std::int64_t>(todo.size());  // the dispatcher re-queues them
    todo.clear();
    stats.results_resent += static_cast<std::int64_t>(unacked.size());
    stats.connected = false;
  }
  if (socket) {
    socket->close();
    socket.reset();
  }
  Log()->debug("worker {}: reconnecting to {}: {}", display_name, options.endpoint, why);
  Connect(now);
}

void Worker::Impl::HandleJob(const ControlMessage& c, Parts& parts) {
  const Json& o = c.object;
  const auto session_id = UintField(o, "session", std::numeric_limits<std::uint64_t>::max());
  const auto job_id = UintField(o, "job", std::numeric_limits<std::uint64_t>::max());
  const auto trigger = TriggerField(o);
  const auto frames = UintField(o, "frames", kMaxFramesPerJob);
  if (!session_id.ok() || !job_id.ok() || !trigger.ok() || !frames.ok() || *frames == 0) {
    Malformed("recon.job: needs session, job, trigger_index and 1.." +
              std::to_string(kMaxFramesPerJob) + " frames");
    {
      std::lock_guard lock(mu);
      ++stats.jobs_received;
    }
    return SendReady(1);  // whatever it was, it took no slot
  }
  const JobKey key{*session_id, *job_id, *trigger};
  auto fail = [&](const std::string& why) {
    Malformed("recon.job " + ToString(JobId(*job_id)) + ": " + why);
    Unacked u;
    u.failure = true;
    AppendControl(&u.control, "recon.failed",
                  {{"v", kProtocolVersion},
                   {"session", key.session},
                   {"job", key.job},
                   {"trigger_index", key.trigger},
                   {"code", StatusCodeName(StatusCode::kInvalidArgument)},
                   {"error", "the worker could not decode the job: " + why}});
    auto& slot = unacked[key] = std::move(u);
    SendUnacked(key, slot, MonotonicNowNs());
    SendReady(1);
  };
  {
    std::lock_guard lock(mu);
    ++stats.jobs_received;
  }
  if (parts.size() != 2 + 2 * *frames) {
    return fail("announces " + std::to_string(*frames) + " frames but has " +
                std::to_string(parts.size() - 2) + " data parts");
  }
  FrameSetJob job;
  job.meta.trigger_index = TriggerIndex(*trigger);
  if (const auto m = o.find("missing"); m != o.end()) {
    if (!m->is_array() || m->size() > 65536) return fail("'missing' is not an array of cameras");
    for (const Json& c_id : *m) {
      if (!c_id.is_number_unsigned() || c_id.get<std::uint64_t>() > 65535)
        return fail("'missing' holds something that is not a camera id");
      job.meta.missing.push_back(CameraId(static_cast<std::uint16_t>(c_id.get<std::uint64_t>())));
    }
  }
  for (std::uint64_t i = 0; i < *frames; ++i) {
    auto keeper = std::make_shared<zmq::message_t>(std::move(parts[3 + 2 * i]));
    const std::span<const std::uint8_t> pixels = Bytes(*keeper);
    auto frame = wire::DecodeFrame(Bytes(parts[2 + 2 * i]), pixels, keeper);
    if (!frame.ok()) return fail("frame " + std::to_string(i) + ": " + frame.status().message());
    if (frame->meta.trigger_index != job.meta.trigger_index) {
      return fail(ToString(frame->meta.camera_id) + "'s frame is of " +
                  ToString(frame->meta.trigger_index));
    }
    job.meta.present.push_back(frame->meta.camera_id);
    job.frames.push_back(std::move(*frame));
  }
  if (Status s = job.Validate(); !s.ok()) return fail(s.message());
  bool hand_back = false;
  {
    std::lock_guard lock(mu);
    if (draining || Held() >= capacity || unacked.count(key) > 0) {
      hand_back = true;
      ++stats.returned;
    } else {
      todo.push_back(Todo{key, std::move(job)});
    }
  }
  if (hand_back) {
    SendControl("recon.return", {{"session", key.session}, {"job", key.job}});
  } else {
    cv.notify_one();
  }
}

void Worker::Impl::HandleMessage(Parts& parts, std::int64_t now) {
  auto control = DecodeControl(parts, 0);
  if (!control.ok()) return Malformed(control.status().message());
  const std::string& subject = control->subject;
  if (subject != "recon.job" && parts.size() != 2) {
    return Malformed(subject + " with data parts");
  }
  if (subject == "recon.heartbeat" || subject == "recon.ack" || subject == "recon.job" ||
      subject == "recon.reset") {
    last_heard_ns = now;
    if (!heard) {
      heard = true;
      Log()->info("worker {}: connected to the dispatcher at {}", display_name, options.endpoint);
    }
    std::lock_guard lock(mu);
    stats.connected = true;
    stats.state = "connected to " + options.endpoint;
  }
  if (subject == "recon.heartbeat") return;
  if (subject == "recon.job") return HandleJob(*control, parts);
  if (subject == "recon.ack") {
    const auto session_id =
        UintField(control->object, "session", std::numeric_limits<std::uint64_t>::max());
    const auto job_id =
        UintField(control->object, "job", std::numeric_limits<std::uint64_t>::max());
    if (!session_id.ok() || !job_id.ok()) return Malformed("recon.ack: needs session and job");
    auto it = unacked.find(JobKey{*session_id, *job_id, 0});
    if (it == unacked.end()) return;  // acknowledged before (a resend crossed the ACK)
    {
      std::lock_guard lock(mu);
      ++(it->second.failure ? stats.failed : stats.completed);
    }
    unacked.erase(it);
    return;
  }
  if (subject == "recon.reset") {
    {
      std::lock_guard lock(mu);
      ++stats.resets;
    }
    if (!draining) Reconnect(now, "the dispatcher does not know this worker");
    return;
  }
  Malformed("unknown message '" + subject + "'");
}

void Worker::Impl::ComputeLoop() {
  while (true) {
    Todo item;
    {
      std::unique_lock lock(mu);
      cv.wait(lock, [&] { return compute_stop || !todo.empty(); });
      if (compute_stop) return;
      item = std::move(todo.front());
      todo.pop_front();
      computing = item.key;
    }
    const std::int64_t start = MonotonicNowNs();
    Result<JobResult> result = Internal("the job function did not run");
    try {
      result = fn(item.job);
    } catch (const std::exception& e) {
      result = Internal(std::string("the job function threw: ") + e.what());
    }
    const double ms = MsBetween(start, MonotonicNowNs());
    item.job = FrameSetJob();  // the frames (and the received messages) are freed here
    {
      std::lock_guard lock(mu);
      computing.reset();
      finished.push_back(Finished{item.key, std::move(result), ms});
    }
    wake.Notify();
  }
}

void Worker::Impl::SocketLoop() {
  const std::int64_t start = MonotonicNowNs();
  SetState("connecting to " + options.endpoint);
  Connect(start);
  std::int64_t next_heartbeat = start + Ms(options.heartbeat_interval);
  std::int64_t drain_deadline = 0;
  Parts parts;
  while (true) {
    std::int64_t now = MonotonicNowNs();
    if (stop_requested && !draining) {
      std::deque<Todo> back;
      {
        std::lock_guard lock(mu);
        draining = true;
        back.swap(todo);
        stats.returned += static_cast<std::int64_t>(back.size());
      }
      for (const Todo& t : back)
        SendControl("recon.return", {{"session", t.key.session}, {"job", t.key.job}});
      drain_deadline = now + Ms(options.drain_timeout);
    }
    if (draining) {
      bool busy;
      std::optional<JobKey> current;
      {
        std::lock_guard lock(mu);
        busy = computing.has_value() || !finished.empty();
        current = computing;
      }
      const bool connected = heard && now - last_heard_ns <= Ms(options.dispatcher_timeout);
      if (!busy && (unacked.empty() || !connected)) break;
      if (now >= drain_deadline) {
        if (current) {
          SendControl("recon.return", {{"session", current->session}, {"job", current->job}});
          std::lock_guard lock(mu);
          ++stats.returned;
        }
        break;
      }
    }
    // Wait for a message, a finished job or the next timer.
    std::int64_t wake_at = next_heartbeat;
    for (const auto& [key, u] : unacked) wake_at = std::min(wake_at, u.resend_ns);
    if (draining) wake_at = std::min(wake_at, drain_deadline);
    wake_at = std::min(wake_at, (heard ? last_heard_ns : connected_ns) +
                                    Ms(options.dispatcher_timeout) + kNsPerMs);
    bool readable = socket && PollIn(*socket, wake, wake_at - now);
    if (!socket) {
      std::this_thread::sleep_for(std::chrono::milliseconds(std::clamp<std::int64_t>(
          (wake_at - now) / kNsPerMs, 1, 100)));  // nothing to poll: a failed connect
    }
    if (readable) {
      bool overflow = false;
      for (int n = 0;
           n < 1000 && socket && ReceiveParts(*socket, &parts, kMaxPartsToWorker, &overflow); ++n) {
        if (overflow) {
          Malformed("a message of more than " + std::to_string(kMaxPartsToWorker) + " parts");
        } else {
          HandleMessage(parts, MonotonicNowNs());
        }
      }
    }
    now = MonotonicNowNs();
    // Results of the compute thread.
    std::deque<Finished> done;
    {
      std::lock_guard lock(mu);
      done.swap(finished);
    }
    for (Finished& f : done) {
      Unacked u;
      try {
        if (f.result.ok()) {
          auto data = std::make_shared<std::vector<std::uint8_t>>(std::move(f.result->bytes));
          if (!IsValidKind(f.result->kind)) {
            f.result = Internal("the job function returned a result kind '" +
                                Printable(f.result->kind, 40) +
                                "' that is not 1..32 characters of [a-z0-9/._-]");
          } else if (!f.result->stats.is_object() ||
                     JsonDepth(f.result->stats, kMaxStatsDepth + 1) > kMaxStatsDepth) {
            f.result = Internal(
                "the job function returned stats that are not a JSON object of "
                "depth <= " +
                std::to_string(kMaxStatsDepth));
          } else {
            AppendControl(&u.control, "recon.result",
                          {{"v", kProtocolVersion},
                           {"session", f.key.session},
                           {"job", f.key.job},
                           {"trigger_index", f.key.trigger},
                           {"kind", f.result->kind},
                           {"bytes", data->size()},
                           {"crc32c", Crc32c(*data)},
                           {"stats", f.result->stats},
                           {"compute_ms", f.compute_ms}});
            u.data = std::move(data);
          }
        }
      } catch (const nlohmann::json::exception& e) {  // stats with text that is not UTF-8
        u.control.clear();
        f.result = Internal(std::string("the job function's stats do not serialize: ") + e.what());
      }
      if (!f.result.ok()) {
        u.control.clear();
        u.failure = true;
        AppendControl(&u.control, "recon.failed",
                      {{"v", kProtocolVersion},
                       {"session", f.key.session},
                       {"job", f.key.job},
                       {"trigger_index", f.key.trigger},
                       {"code", StatusCodeName(f.result.status().code())},
                       {"error", Printable(f.result.status().message(), kMaxErrorBytes)}});
      }
      auto& slot = unacked[f.key] = std::move(u);
      SendUnacked(f.key, slot, now);
      SendReady(1);
    }
    // Resends.
    for (auto& [key, u] : unacked) {
      if (now >= u.resend_ns) {
        {
          std::lock_guard lock(mu);
          ++stats.results_resent;
        }
        SendUnacked(key, u, now);
      }
    }
    if (now >= next_heartbeat) {
      next_heartbeat = now + Ms(options.heartbeat_interval);
      SendControl("recon.heartbeat", Json::object());
    }
    // A silent dispatcher: reconnect (it may have restarted, or the network may be back).
    const std::int64_t quiet_since = heard ? last_heard_ns : connected_ns;
    if (now - quiet_since > Ms(options.dispatcher_timeout)) {
      if (heard || silent_since_ns == 0) silent_since_ns = quiet_since;
      const double silent_s = static_cast<double>(now - silent_since_ns) / kNsPerSecond;
      {
        std::lock_guard lock(mu);
        stats.connected = false;
        stats.state = fmt::format("no dispatcher at {} for {:.1f} s; reconnecting (attempt {})",
                                  options.endpoint, silent_s, stats.reconnects + 1);
      }
      if (heard) {
        Log()->warn("worker {}: no word from the dispatcher at {} for {} ms; reconnecting",
                    display_name, options.endpoint, options.dispatcher_timeout.count());
      } else if (stats.reconnects == 0) {
        Log()->warn("worker {}: no dispatcher answers at {}; retrying every {} ms", display_name,
                    options.endpoint, options.dispatcher_timeout.count());
      }
      if (draining) {
        heard = false;
        connected_ns = now;
      } else {
        Reconnect(now, "the dispatcher is silent");
      }
    } else if (heard) {
      silent_since_ns = 0;
    }
  }
  if (socket) {
    SendControl("recon.bye", Json::object());
    socket->set(zmq::sockopt::linger, 500);  // let the bye (and returns) leave
    socket->close();
    socket.reset();
  }
  std::lock_guard lock(mu);
  stats.connected = false;
  stats.state = "stopped";
}

Result<std::unique_ptr<Worker>> Worker::Start(WorkerOptions options, JobFunction job,
                                              zmq::context_t* context) {
  ENSEMBLE_RETURN_IF_ERROR(options.Validate());
  if (!job) return InvalidArgument("the worker has no job function");
  auto impl = std::make_unique<Impl>();
  if (!impl->wake.ok()) return IoError(std::string("eventfd: ") + std::strerror(errno));
  impl->options = std::move(options);
  impl->fn = std::move(job);
  if (context == nullptr) {
    impl->own_context = std::make_unique<zmq::context_t>(1);
    context = impl->own_context.get();
  }
  impl->context = context;
  impl->host = HostName();
  impl->pid = getpid();
  impl->capacity = 1 + impl->options.prefetch;
  impl->display_name = impl->options.name + "@" + impl->host + ":" + std::to_string(impl->pid);
  auto w = std::unique_ptr<Worker>(new Worker());
  w->display_name_ = impl->display_name;
  Impl* p = impl.get();
  impl->compute_thread = std::thread([p] { p->ComputeLoop(); });
  impl->socket_thread = std::thread([p] { p->SocketLoop(); });
  w->impl_ = std::move(impl);
  return w;
}

Worker::~Worker() {
  Stop();
}

void Worker::Stop() {
  if (!impl_) return;
  Impl& m = *impl_;
  m.stop_requested = true;
  m.wake.Notify();
  if (m.socket_thread.joinable()) m.socket_thread.join();
  {
    std::lock_guard lock(m.mu);
    m.compute_stop = true;
  }
  m.cv.notify_all();
  if (m.compute_thread.joinable()) m.compute_thread.join();  // after the job function returns
}

WorkerStats Worker::stats() const {
  std::lock_guard lock(impl_->mu);
  return impl_->stats;
}

}  // namespace ensemble::reconstruct
