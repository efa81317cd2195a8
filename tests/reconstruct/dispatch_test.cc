#include "reconstruct/dispatch.h"

#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdlib>
#include <iostream>
#include <map>
#include <mutex>
#include <random>
#include <thread>

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <zmq_addon.hpp>

#include "core/checksum.h"
#include "core/time.h"
#include "core/wire.h"

namespace ensemble::reconstruct {
namespace {

using namespace std::chrono_literals;
using ::testing::HasSubstr;
using ::testing::StartsWith;

// Generous: a loaded 2-core machine (or the sanitizers) may stall a thread for a while.
constexpr auto kLong = 15s;

FrameSetJob MakeJob(std::int64_t trigger, int cameras = 4) {
  FrameSetJob job;
  job.meta.trigger_index = TriggerIndex(trigger);
  std::mt19937 rng(static_cast<std::uint32_t>(trigger) * 7919u + 1u);
  for (int c = 0; c < cameras; ++c) {
    Frame f;
    f.meta.camera_id = CameraId(static_cast<std::uint16_t>(c));
    f.meta.trigger_index = job.meta.trigger_index;
    f.meta.host_ns = HostNs(1'000 + trigger);
    f.image = Image(32, 24, PixelFormat::kBayerRG8);
    for (std::size_t i = 0; i < f.image.size_bytes(); ++i) f.image.data()[i] = rng() & 0xff;
    job.meta.present.push_back(f.meta.camera_id);
    job.frames.push_back(std::move(f));
  }
  job.meta.missing = {CameraId(9)};
  return job;
}

// An ipc endpoint of this test alone; its socket file is removed when the test ends.
class UniqueIpc {
 public:
  explicit UniqueIpc(const char* what) {
    static std::atomic<int> n{0};
    path_ = "/tmp/ensemble-dispatch-test-" + std::to_string(getpid()) + "-" + what + "-" +
            std::to_string(n++) + ".ipc";
  }
  ~UniqueIpc() { unlink(path_.c_str()); }
  operator std::string() const { return "ipc://" + path_; }  // NOLINT(google-explicit-constructor)

 private:
  std::string path_;
};

std::string UniqueInproc(const char* what) {
  static std::atomic<int> n{0};
  return std::string("inproc://dispatch-test-") + what + "-" + std::to_string(n++);
}

// Awaits a condition that other threads make true (polled: the stats have no notification).
bool Eventually(const std::function<bool()>& condition, std::chrono::milliseconds timeout = kLong) {
  const auto end = std::chrono::steady_clock::now() + timeout;
  while (!condition()) {
    if (std::chrono::steady_clock::now() > end) return false;
    std::this_thread::sleep_for(2ms);
  }
  return true;
}

// Every outcome the dispatcher delivers, in delivery order.
class Collector {
 public:
  std::function<void(JobOutcome&&)> Callback() {
    return [this](JobOutcome&& o) {
      std::lock_guard lock(mu_);
      outcomes_.push_back(std::move(o));
      cv_.notify_all();
    };
  }
  bool WaitForCount(std::size_t n, std::chrono::milliseconds timeout = kLong) {
    std::unique_lock lock(mu_);
    return cv_.wait_for(lock, timeout, [&] { return outcomes_.size() >= n; });
  }
  std::vector<JobOutcome> Snapshot() {
    std::lock_guard lock(mu_);
    return outcomes_;
  }
  // Outcomes per trigger index.
  std::map<std::int64_t, int> Counts() {
    std::lock_guard lock(mu_);
    std::map<std::int64_t, int> counts;
    for (const JobOutcome& o : outcomes_) ++counts[o.trigger_index.value()];
    return counts;
  }

 private:
  std::mutex mu_;
  std::condition_variable cv_;
  std::vector<JobOutcome> outcomes_;
};

// A job function that blocks until the test opens the gate (a worker that hangs, or is slow).
class Gate {
 public:
  void Enter() {
    std::unique_lock lock(mu_);
    ++entered_;
    cv_.notify_all();
    cv_.wait(lock, [&] { return open_; });
  }
  void Open() {
    std::lock_guard lock(mu_);
    open_ = true;
    cv_.notify_all();
  }
  bool WaitEntered(int n, std::chrono::milliseconds timeout = kLong) {
    std::unique_lock lock(mu_);
    return cv_.wait_for(lock, timeout, [&] { return entered_ >= n; });
  }

 private:
  std::mutex mu_;
  std::condition_variable cv_;
  int entered_ = 0;
  bool open_ = false;
};

// The checksum job with some simulated compute time.
JobFunction SlowChecksum(std::chrono::milliseconds compute) {
  return [compute, checksum = MakeChecksumJobFunction()](const FrameSetJob& job) {
    std::this_thread::sleep_for(compute);
    return checksum(job);
  };
}

DispatcherOptions FastDispatcher(std::string endpoint, Collector& collector) {
  DispatcherOptions o;
  o.endpoint = std::move(endpoint);
  o.heartbeat_interval = 50ms;
  o.heartbeat_timeout = 1000ms;
  o.max_queued_jobs = 100;
  o.on_outcome = collector.Callback();
  return o;
}

WorkerOptions FastWorker(std::string endpoint, std::string name) {
  WorkerOptions o;
  o.endpoint = std::move(endpoint);
  o.name = std::move(name);
  o.heartbeat_interval = 50ms;
  o.dispatcher_timeout = 2000ms;
  o.ack_timeout = 500ms;
  return o;
}

const WorkerReport* FindWorker(const DispatcherStats& s, const std::string& prefix) {
  for (const WorkerReport& w : s.workers) {
    if (w.alive && w.name.rfind(prefix, 0) == 0) return &w;
  }
  return nullptr;
}

// Every trigger in [first, first + n) delivered exactly once, done, with the right checksums.
void ExpectAllDoneOnce(Collector& collector, std::int64_t first, int n) {
  const auto counts = collector.Counts();
  EXPECT_EQ(counts.size(), static_cast<std::size_t>(n));
  for (std::int64_t t = first; t < first + n; ++t) {
    auto it = counts.find(t);
    ASSERT_NE(it, counts.end()) << "trigger " << t << " never delivered";
    EXPECT_EQ(it->second, 1) << "trigger " << t << " delivered " << it->second << " times";
  }
  for (const JobOutcome& o : collector.Snapshot()) {
    EXPECT_EQ(o.state, OutcomeState::kDone)
        << ToString(o.trigger_index) << ": " << o.status.ToString();
    EXPECT_EQ(o.result.kind, "test/crc32c");
    EXPECT_EQ(o.result.bytes, FrameChecksums(MakeJob(o.trigger_index.value())))
        << ToString(o.trigger_index) << ": the frames did not arrive intact";
    EXPECT_EQ(o.result.stats.value("cameras", 0), 4);
    EXPECT_EQ(o.result.stats.value("trigger_index", -1), o.trigger_index.value());
  }
}

TEST(Dispatch, SeveralWorkersShareTheLoadAndResultsArePublished) {
  zmq::context_t context(1);
  Collector collector;
  DispatcherOptions options = FastDispatcher(UniqueInproc("share"), collector);
  options.publish_endpoint = UniqueInproc("share-pub");
  auto dispatcher = Dispatcher::Start(options, &context);
  ASSERT_TRUE(dispatcher.ok()) << dispatcher.status().ToString();
  zmq::socket_t sub(context, zmq::socket_type::sub);
  sub.set(zmq::sockopt::subscribe, "");
  sub.set(zmq::sockopt::linger, 0);
  sub.connect((*dispatcher)->publish_endpoint());

  std::vector<std::unique_ptr<Worker>> workers;
  for (int i = 0; i < 3; ++i) {
    WorkerOptions w = FastWorker(options.endpoint, "share" + std::to_string(i));
    w.prefetch = i == 0 ? 1 : 0;  // one worker holds a second frame set ahead
    auto worker = Worker::Start(w, SlowChecksum(10ms), &context);
    ASSERT_TRUE(worker.ok()) << worker.status().ToString();
    workers.push_back(std::move(*worker));
  }
  ASSERT_TRUE(Eventually([&] { return (*dispatcher)->stats().workers_alive == 3; }));
  constexpr int kJobs = 60;
  for (int t = 0; t < kJobs; ++t) ASSERT_TRUE((*dispatcher)->Submit(MakeJob(t)).ok());
  ASSERT_TRUE((*dispatcher)->WaitUntilIdle(kLong));
  ExpectAllDoneOnce(collector, 0, kJobs);

  const DispatcherStats s = (*dispatcher)->stats();
  EXPECT_EQ(s.submitted, kJobs);
  EXPECT_EQ(s.completed, kJobs);
  EXPECT_EQ(s.dispatched, kJobs);
  EXPECT_EQ(s.redispatched, 0);
  EXPECT_EQ(s.duplicates, 0);
  EXPECT_EQ(s.malformed, 0);
  EXPECT_EQ(s.delivered, kJobs);
  std::int64_t total = 0;
  for (int i = 0; i < 3; ++i) {
    const WorkerReport* w = FindWorker(s, "share" + std::to_string(i) + "@");
    ASSERT_NE(w, nullptr);
    EXPECT_GE(w->completed, 5) << w->name << " did not get its share";
    total += w->completed;
    std::cout << "[ measured ] " << w->name << ": " << w->completed << " frame sets\n";
  }
  EXPECT_EQ(total, kJobs);

  // Every result was published, intact.
  std::map<std::int64_t, int> published;
  while (published.size() < static_cast<std::size_t>(kJobs)) {
    zmq::pollitem_t item{sub.handle(), 0, ZMQ_POLLIN, 0};
    ASSERT_EQ(zmq::poll(&item, 1, std::chrono::milliseconds(5000)), 1) << "publication missing";
    std::vector<zmq::message_t> parts;
    ASSERT_TRUE(zmq::recv_multipart(sub, std::back_inserter(parts)).has_value());
    auto output = DecodePublishedOutput(parts);
    ASSERT_TRUE(output.ok()) << output.status().ToString();
    EXPECT_EQ(output->result.bytes, FrameChecksums(MakeJob(output->trigger_index.value())));
    EXPECT_THAT(output->worker, StartsWith("share"));
    ++published[output->trigger_index.value()];
  }
  for (const auto& [t, n] : published) EXPECT_EQ(n, 1) << "trigger " << t;
  EXPECT_EQ((*dispatcher)->stats().published, kJobs);
  // A published message cut short or bent does not decode.
  std::vector<zmq::message_t> two;
  two.emplace_back(3);
  two.emplace_back(3);
  EXPECT_FALSE(DecodePublishedOutput(two).ok());

  workers.clear();
  (*dispatcher)->Stop();
  sub.close();
}

// What a forked worker process runs; never returns (exits the child).
[[noreturn]] void RunWorkerProcess(const std::string& endpoint, const std::string& name,
                                   int hang_on_job) {
  sigset_t stop;
  sigemptyset(&stop);
  sigaddset(&stop, SIGTERM);
  pthread_sigmask(SIG_BLOCK, &stop, nullptr);
  auto calls = std::make_shared<std::atomic<int>>(0);
  JobFunction fn = [calls, hang_on_job, slow = SlowChecksum(15ms)](const FrameSetJob& job) {
    if (++*calls == hang_on_job) {
      while (true) pause();  // holds this frame set until it is killed
    }
    return slow(job);
  };
  WorkerOptions o = FastWorker(endpoint, name);
  auto worker = Worker::Start(o, fn);
  if (!worker.ok()) _exit(3);
  int sig = 0;
  sigwait(&stop, &sig);
  (*worker)->Stop();
  const bool clean = (*worker)->stats().state == "stopped";
  worker->reset();
  _exit(clean ? 0 : 4);
}

// Kills (SIGKILL) or freezes (SIGSTOP) every child still there when the test ends, however.
class Children {
 public:
  ~Children() {
    for (pid_t pid : pids_) {
      kill(pid, SIGKILL);
      waitpid(pid, nullptr, 0);
    }
  }
  void Add(pid_t pid) { pids_.push_back(pid); }
  void Reaped(pid_t pid) { std::erase(pids_, pid); }

 private:
  std::vector<pid_t> pids_;
};

// Three worker processes share a take; the victim, after two frame sets, holds a third forever
// and then gets `signal`: SIGKILL (its connection closes) or SIGSTOP (it hangs, connected).
void VictimScenario(int signal, const char* what) {
  const UniqueIpc ipc(what);
  const std::string endpoint = ipc;
  // Fork before this process starts any thread (the workers connect before the bind).
  Children children;
  std::vector<pid_t> pids;
  for (int i = 0; i < 3; ++i) {
    const pid_t pid = fork();
    ASSERT_GE(pid, 0);
    if (pid == 0) {
      if (i == 0) RunWorkerProcess(endpoint, "victim", /*hang_on_job=*/3);
      RunWorkerProcess(endpoint, "steady" + std::to_string(i), /*hang_on_job=*/0);
    }
    children.Add(pid);
    pids.push_back(pid);
  }
  const pid_t victim = pids[0];

  Collector collector;
  DispatcherOptions options = FastDispatcher(endpoint, collector);
  auto dispatcher = Dispatcher::Start(options);
  ASSERT_TRUE(dispatcher.ok()) << dispatcher.status().ToString();
  ASSERT_TRUE(Eventually([&] { return (*dispatcher)->stats().workers_alive == 3; }))
      << "the forked workers did not connect";
  constexpr int kJobs = 40;
  const auto start = std::chrono::steady_clock::now();
  for (int t = 0; t < kJobs; ++t) ASSERT_TRUE((*dispatcher)->Submit(MakeJob(100 + t)).ok());

  // The victim has done two frame sets and holds a third, which it will never finish.
  ASSERT_TRUE(Eventually([&] {
    const DispatcherStats s = (*dispatcher)->stats();
    const WorkerReport* w = FindWorker(s, "victim@");
    return w != nullptr && w->completed >= 2 && w->in_flight >= 1;
  }));
  ASSERT_EQ(kill(victim, signal), 0);
  const auto killed = std::chrono::steady_clock::now();
  ASSERT_TRUE(Eventually([&] { return (*dispatcher)->stats().requeued >= 1; }));
  const auto detected = std::chrono::steady_clock::now();

  ASSERT_TRUE((*dispatcher)->WaitUntilIdle(kLong));
  const auto end = std::chrono::steady_clock::now();
  ExpectAllDoneOnce(collector, 100, kJobs);
  const DispatcherStats s = (*dispatcher)->stats();
  EXPECT_GE(s.redispatched, 1);
  EXPECT_GE(s.requeued, 1);
  EXPECT_EQ(s.workers_lost, 1);
  EXPECT_EQ(s.completed, kJobs);
  EXPECT_EQ(s.abandoned, 0);
  int by_victim = 0;
  for (const JobOutcome& o : collector.Snapshot()) by_victim += o.worker.rfind("victim@", 0) == 0;
  EXPECT_EQ(by_victim, 2) << "the victim's results are the two it finished before it was lost";
  const double detect_ms = std::chrono::duration<double, std::milli>(detected - killed).count();
  if (signal == SIGSTOP) {
    EXPECT_GE(detect_ms, options.heartbeat_timeout.count() * 0.9) << "presumed dead too early";
  }
  std::cout << "[ measured ] " << kJobs << " frame sets over 3 worker processes, one "
            << (signal == SIGKILL ? "SIGKILLed" : "SIGSTOPped") << ": " << s.dispatched
            << " dispatches, " << s.redispatched << " re-dispatched, " << s.duplicates
            << " duplicates; lost worker detected in " << detect_ms << " ms; all delivered in "
            << std::chrono::duration<double, std::milli>(end - start).count() << " ms\n";

  int status = 0;
  if (signal != SIGKILL) kill(victim, SIGKILL);
  ASSERT_EQ(waitpid(victim, &status, 0), victim);
  children.Reaped(victim);
  EXPECT_TRUE(WIFSIGNALED(status));
  // The others stop cleanly on SIGTERM and exit 0.
  for (std::size_t i = 1; i < pids.size(); ++i) ASSERT_EQ(kill(pids[i], SIGTERM), 0);
  for (std::size_t i = 1; i < pids.size(); ++i) {
    ASSERT_TRUE(Eventually([&] { return waitpid(pids[i], &status, WNOHANG) > 0; }))
        << "worker process " << pids[i] << " did not stop on SIGTERM";
    children.Reaped(pids[i]);
    EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << "status " << status;
  }
  EXPECT_TRUE(Eventually([&] { return (*dispatcher)->stats().workers_alive == 0; }));
  EXPECT_EQ((*dispatcher)->stats().workers_lost, 1) << "a worker that says bye is not lost";
  (*dispatcher)->Stop();
}

TEST(Dispatch, WorkerProcessKilledMidTakeEveryFrameSetExactlyOnce) {
  VictimScenario(SIGKILL, "kill");
}

TEST(Dispatch, WorkerProcessHungMidTakeIsPresumedDeadEveryFrameSetExactlyOnce) {
  VictimScenario(SIGSTOP, "stop");
}

TEST(Dispatch, SlowWorkerPresumedDeadAnswersLateAndItsDuplicateIsDropped) {
  zmq::context_t context(1);
  Collector collector;
  DispatcherOptions options = FastDispatcher(UniqueInproc("slow"), collector);
  options.heartbeat_timeout = 300ms;
  auto dispatcher = Dispatcher::Start(options, &context);
  ASSERT_TRUE(dispatcher.ok());

  Gate gate;
  WorkerOptions slow_options = FastWorker(options.endpoint, "slow");
  slow_options.heartbeat_interval = 60s;  // silent while it computes: presumed dead
  slow_options.dispatcher_timeout = 60s;
  auto checksum = MakeChecksumJobFunction();
  auto slow = Worker::Start(
      slow_options,
      [&](const FrameSetJob& job) {
        gate.Enter();
        return checksum(job);
      },
      &context);
  ASSERT_TRUE(slow.ok());
  ASSERT_TRUE(Eventually([&] { return (*dispatcher)->stats().workers_alive == 1; }));
  ASSERT_TRUE((*dispatcher)->Submit(MakeJob(7)).ok());
  ASSERT_TRUE(gate.WaitEntered(1));

  auto fast = Worker::Start(FastWorker(options.endpoint, "fast"), checksum, &context);
  ASSERT_TRUE(fast.ok());
  ASSERT_TRUE(collector.WaitForCount(1));  // done by the fast worker after the slow one's loss
  EXPECT_THAT(collector.Snapshot()[0].worker, StartsWith("fast@"));
  EXPECT_EQ(collector.Snapshot()[0].attempts, 2);

  gate.Open();  // the slow worker answers, late
  ASSERT_TRUE(Eventually([&] { return (*dispatcher)->stats().duplicates == 1; }));
  ASSERT_TRUE(Eventually([&] { return (*slow)->stats().completed == 1; }))
      << "the late result was not acknowledged";
  ExpectAllDoneOnce(collector, 7, 1);
  const DispatcherStats s = (*dispatcher)->stats();
  EXPECT_EQ(s.completed, 1);
  EXPECT_EQ(s.workers_lost, 1);
  EXPECT_EQ(s.redispatched, 1);
  EXPECT_EQ(s.delivered, 1);
  (*fast)->Stop();
  (*slow)->Stop();
  (*dispatcher)->Stop();
  EXPECT_EQ(collector.Snapshot().size(), 1u);
}

TEST(Dispatch, WorkerRetriesWithoutADispatcherAndSurvivesARestart) {
  zmq::context_t context(1);
  const UniqueIpc ipc("restart");
  const std::string endpoint = ipc;
  Gate gate;
  auto checksum = MakeChecksumJobFunction();
  WorkerOptions wo = FastWorker(endpoint, "patient");
  wo.dispatcher_timeout = 200ms;
  auto worker = Worker::Start(
      wo,
      [&](const FrameSetJob& job) {
        if (job.meta.trigger_index == TriggerIndex(100)) gate.Enter();
        return checksum(job);
      },
      &context);
  ASSERT_TRUE(worker.ok());
  ASSERT_TRUE(Eventually([&] { return (*worker)->stats().reconnects >= 2; }));
  {
    const WorkerStats s = (*worker)->stats();
    EXPECT_FALSE(s.connected);
    EXPECT_THAT(s.state, HasSubstr("no dispatcher at " + endpoint));
  }

  Collector first;
  auto d1 = Dispatcher::Start(FastDispatcher(endpoint, first), &context);
  ASSERT_TRUE(d1.ok()) << d1.status().ToString();
  for (int t = 0; t < 5; ++t) ASSERT_TRUE((*d1)->Submit(MakeJob(t)).ok());
  ASSERT_TRUE((*d1)->WaitUntilIdle(kLong));
  ExpectAllDoneOnce(first, 0, 5);
  EXPECT_TRUE((*worker)->stats().connected);

  // The dispatcher goes away while the worker computes; its successor gets the stale result.
  ASSERT_TRUE((*d1)->Submit(MakeJob(100)).ok());
  ASSERT_TRUE(gate.WaitEntered(1));
  (*d1)->Stop();
  ASSERT_EQ(first.Snapshot().size(), 6u);
  EXPECT_EQ(first.Snapshot().back().state, OutcomeState::kCancelled);

  Collector second;
  auto d2 = Dispatcher::Start(FastDispatcher(endpoint, second), &context);
  ASSERT_TRUE(d2.ok()) << d2.status().ToString();
  EXPECT_NE((*d2)->session(), (*d1)->session());
  gate.Open();
  ASSERT_TRUE(Eventually([&] { return (*d2)->stats().stale >= 1; }));
  for (int t = 200; t < 205; ++t) ASSERT_TRUE((*d2)->Submit(MakeJob(t)).ok());
  ASSERT_TRUE((*d2)->WaitUntilIdle(kLong));
  ExpectAllDoneOnce(second, 200, 5);
  EXPECT_EQ((*d2)->stats().duplicates, 0);
  (*worker)->Stop();
  (*d2)->Stop();
}

// Parts of a message as a fake peer sends them.
std::vector<zmq::message_t> Json2(std::string_view subject, const nlohmann::json& object) {
  const wire::EncodedMessage m = wire::EncodeJson(subject, object);
  std::vector<zmq::message_t> parts;
  parts.emplace_back(m.metadata.data(), m.metadata.size());
  parts.emplace_back(m.payload.data(), m.payload.size());
  return parts;
}

void SendAll(zmq::socket_t& s, std::vector<zmq::message_t> parts) {
  ASSERT_TRUE(zmq::send_multipart(s, parts).has_value());
}

TEST(Dispatch, MalformedMessagesFromAFakeWorkerAreCountedAndDropped) {
  zmq::context_t context(1);
  Collector collector;
  DispatcherOptions options = FastDispatcher(UniqueInproc("fake-worker"), collector);
  auto dispatcher = Dispatcher::Start(options, &context);
  ASSERT_TRUE(dispatcher.ok());
  const std::uint64_t session = (*dispatcher)->session();
  zmq::socket_t fake(context, zmq::socket_type::dealer);
  fake.set(zmq::sockopt::linger, 0);
  fake.connect(options.endpoint);

  const nlohmann::json who = {{"name", "fake"}, {"host", "h"}, {"pid", 1}};
  int sent = 0;
  auto send = [&](std::vector<zmq::message_t> parts) {
    SendAll(fake, std::move(parts));
    ++sent;
  };
  std::vector<zmq::message_t> one;
  one.emplace_back(std::string_view("hello"));
  send(std::move(one));  // one part
  {
    auto parts = Json2("recon.ready", {{"v", 1}, {"worker", who}, {"credit", 1}});
    parts[0].rebuild("XXXXXXXXXXXXXXXX", 16);  // not the wire magic
    send(std::move(parts));
  }
  {
    auto frame = wire::EncodeFrame(MakeJob(1).frames[0]);  // a frame where a control belongs
    std::vector<zmq::message_t> parts;
    parts.emplace_back(frame.metadata.data(), frame.metadata.size());
    parts.emplace_back(frame.payload.data(), frame.payload.size());
    send(std::move(parts));
  }
  {
    auto parts = Json2("recon.ready", {{"v", 1}});
    parts[1].rebuild("{not json", 9);
    send(std::move(parts));
  }
  send(Json2("recon.nonsense", {{"v", 1}}));
  send(Json2("recon.ready", {{"v", 2}, {"worker", who}, {"credit", 1}}));
  send(Json2("recon.ready", {{"worker", who}, {"credit", 1}}));
  send(Json2("recon.ready", {{"v", 1}, {"worker", who}, {"credit", "lots"}}));
  send(Json2("recon.ready", {{"v", 1}, {"worker", who}, {"credit", -1}}));
  send(Json2("recon.ready", {{"v", 1}, {"worker", who}, {"credit", 1000}}));
  send(Json2("recon.ready", {{"v", 1}, {"worker", "fake"}, {"credit", 1}}));
  send(Json2(
      "recon.ready",
      {{"v", 1}, {"worker", {{"name", "bad name!"}, {"host", "h"}, {"pid", 1}}}, {"credit", 1}}));
  const nlohmann::json result = {
      {"v", 1},     {"session", session}, {"job", 1}, {"trigger_index", 0}, {"kind", "test/crc32c"},
      {"bytes", 4}, {"crc32c", 0}};
  send(Json2("recon.result", result));  // no data part
  {
    auto parts = Json2("recon.result", result);
    parts.emplace_back(std::string_view("12345"));  // 5 bytes, 4 announced
    send(std::move(parts));
  }
  {
    auto parts = Json2("recon.result", result);
    parts.emplace_back(std::string_view("1234"));  // the CRC does not match
    send(std::move(parts));
  }
  {
    nlohmann::json r = result;
    const std::string data = "1234";
    r["crc32c"] = Crc32c({reinterpret_cast<const std::uint8_t*>(data.data()), data.size()});
    r["job"] = 999;  // never dispatched
    auto parts = Json2("recon.result", r);
    parts.emplace_back(data.data(), data.size());
    send(std::move(parts));
  }
  {
    nlohmann::json r = result;
    const std::string data = "1234";
    r["crc32c"] = Crc32c({reinterpret_cast<const std::uint8_t*>(data.data()), data.size()});
    r["kind"] = "NOT A KIND";
    auto parts = Json2("recon.result", r);
    parts.emplace_back(data.data(), data.size());
    send(std::move(parts));
  }
  send(Json2("recon.failed", {{"v", 1}, {"session", session}, {"job", 1}, {"trigger_index", 0}}));
  {
    std::vector<zmq::message_t> many;
    for (int i = 0; i < 300; ++i) many.emplace_back(std::string_view("x"));
    send(std::move(many));
  }
  ASSERT_TRUE(Eventually([&] { return (*dispatcher)->stats().malformed == sent; }))
      << "counted " << (*dispatcher)->stats().malformed << " of " << sent
      << "; last: " << (*dispatcher)->stats().last_malformed;
  EXPECT_EQ((*dispatcher)->stats().workers_alive, 0u) << "no malformed READY registers a worker";

  // Still serving: a real worker does a job.
  auto worker =
      Worker::Start(FastWorker(options.endpoint, "real"), MakeChecksumJobFunction(), &context);
  ASSERT_TRUE(worker.ok());
  ASSERT_TRUE((*dispatcher)->Submit(MakeJob(0)).ok());
  ASSERT_TRUE((*dispatcher)->WaitUntilIdle(kLong));
  ExpectAllDoneOnce(collector, 0, 1);
  EXPECT_EQ((*dispatcher)->stats().malformed, sent);
  (*worker)->Stop();
  (*dispatcher)->Stop();
  fake.close();
}

// Receives messages on a fake dispatcher's ROUTER until one with `subject` (heartbeats and
// READY in between are skipped); returns its parts without the identity.
std::vector<zmq::message_t> ReceiveSubject(zmq::socket_t& router, std::string* identity,
                                           std::string_view subject) {
  const auto end = std::chrono::steady_clock::now() + kLong;
  while (std::chrono::steady_clock::now() < end) {
    zmq::pollitem_t item{router.handle(), 0, ZMQ_POLLIN, 0};
    if (zmq::poll(&item, 1, std::chrono::milliseconds(100)) == 0) continue;
    std::vector<zmq::message_t> parts;
    if (!zmq::recv_multipart(router, std::back_inserter(parts)).has_value()) continue;
    if (parts.size() < 3) continue;
    *identity = parts[0].to_string();
    auto json =
        wire::DecodeJson({static_cast<const std::uint8_t*>(parts[1].data()), parts[1].size()},
                         {static_cast<const std::uint8_t*>(parts[2].data()), parts[2].size()});
    if (!json.ok() || json->subject != subject) continue;
    parts.erase(parts.begin());
    return parts;
  }
  return {};
}

nlohmann::json ControlOf(const std::vector<zmq::message_t>& parts) {
  auto json =
      wire::DecodeJson({static_cast<const std::uint8_t*>(parts[0].data()), parts[0].size()},
                       {static_cast<const std::uint8_t*>(parts[1].data()), parts[1].size()});
  return json.ok() ? json->object : nlohmann::json();
}

// A recon.job message as the protocol describes it, for a fake dispatcher to send.
std::vector<zmq::message_t> JobMessage(const std::string& identity, std::uint64_t session,
                                       std::uint64_t job_id, const FrameSetJob& job,
                                       int frames_announced) {
  std::vector<zmq::message_t> parts;
  parts.emplace_back(identity.data(), identity.size());
  for (auto& p : Json2("recon.job", {{"v", 1},
                                     {"session", session},
                                     {"job", job_id},
                                     {"trigger_index", job.meta.trigger_index.value()},
                                     {"frames", frames_announced},
                                     {"missing", nlohmann::json::array({9})},
                                     {"attempt", 1}}))
    parts.push_back(std::move(p));
  for (const Frame& f : job.frames) {
    const auto m = wire::EncodeFrame(f);
    parts.emplace_back(m.metadata.data(), m.metadata.size());
    parts.emplace_back(m.payload.data(), m.payload.size());
  }
  return parts;
}

TEST(Dispatch, WorkerDropsMalformedMessagesFromAFakeDispatcher) {
  zmq::context_t context(1);
  const std::string endpoint = UniqueInproc("fake-dispatcher");
  zmq::socket_t router(context, zmq::socket_type::router);
  router.set(zmq::sockopt::linger, 0);
  router.bind(endpoint);
  WorkerOptions wo = FastWorker(endpoint, "target");
  wo.dispatcher_timeout = 60s;  // the fake sends no heartbeats
  auto worker = Worker::Start(wo, MakeChecksumJobFunction(), &context);
  ASSERT_TRUE(worker.ok());

  std::string id;
  const auto ready = ReceiveSubject(router, &id, "recon.ready");
  ASSERT_EQ(ready.size(), 2u);
  EXPECT_EQ(ControlOf(ready)["credit"], 1);
  EXPECT_EQ(ControlOf(ready)["worker"]["name"], "target");

  auto to_worker = [&](std::vector<zmq::message_t> parts) {
    std::vector<zmq::message_t> all;
    all.emplace_back(id.data(), id.size());
    for (auto& p : parts) all.push_back(std::move(p));
    SendAll(router, std::move(all));
  };
  std::vector<zmq::message_t> junk;
  junk.emplace_back(std::string_view("junk"));
  to_worker(std::move(junk));
  {
    auto parts = Json2("recon.heartbeat", {{"v", 1}});
    parts[0].rebuild("ENSMjunkjunkjunk", 16);
    to_worker(std::move(parts));
  }
  to_worker(Json2("recon.whatever", {{"v", 1}}));
  to_worker(Json2("recon.job", {{"v", 1}, {"session", 5}, {"job", "one"}}));
  const std::uint64_t session = 77;
  SendAll(router, JobMessage(id, session, 1, MakeJob(3), /*frames_announced=*/5));
  {
    FrameSetJob mixed = MakeJob(4);
    mixed.frames[1].meta.trigger_index = TriggerIndex(5);  // a frame of another trigger
    SendAll(router, JobMessage(id, session, 2, mixed, 4));
  }
  auto ack = [&](std::uint64_t job) {
    std::vector<zmq::message_t> parts;
    parts.emplace_back(id.data(), id.size());
    for (auto& p : Json2("recon.ack", {{"v", 1}, {"session", session}, {"job", job}}))
      parts.push_back(std::move(p));
    SendAll(router, std::move(parts));
  };
  // The two jobs it could name come back as failures; the rest is dropped.
  for (std::uint64_t job = 1; job <= 2; ++job) {
    const auto failed = ReceiveSubject(router, &id, "recon.failed");
    ASSERT_EQ(failed.size(), 2u);
    EXPECT_EQ(ControlOf(failed)["job"], job);
    EXPECT_THAT(ControlOf(failed)["error"].get<std::string>(), HasSubstr("could not decode"));
    ack(job);
  }
  ASSERT_TRUE(Eventually([&] { return (*worker)->stats().malformed == 6; }))
      << (*worker)->stats().malformed << "; last: " << (*worker)->stats().last_malformed;

  // A well-formed job, built from the protocol's description, is done and acknowledged.
  const FrameSetJob good = MakeJob(11);
  SendAll(router, JobMessage(id, session, 3, good, 4));
  const auto result = ReceiveSubject(router, &id, "recon.result");
  ASSERT_EQ(result.size(), 3u);
  const nlohmann::json control = ControlOf(result);
  EXPECT_EQ(control["job"], 3);
  EXPECT_EQ(control["session"], session);
  EXPECT_EQ(control["trigger_index"], 11);
  EXPECT_EQ(control["kind"], "test/crc32c");
  EXPECT_EQ(control["stats"]["missing"], 1);
  const std::vector<std::uint8_t> bytes(
      static_cast<const std::uint8_t*>(result[2].data()),
      static_cast<const std::uint8_t*>(result[2].data()) + result[2].size());
  EXPECT_EQ(bytes, FrameChecksums(good));
  EXPECT_EQ(control["crc32c"], Crc32c(bytes));
  ack(3);
  ASSERT_TRUE(Eventually([&] { return (*worker)->stats().completed == 1; }));
  EXPECT_EQ((*worker)->stats().failed, 2);
  EXPECT_EQ((*worker)->stats().malformed, 6);
  (*worker)->Stop();
  router.close();
}

TEST(Dispatch, FullQueueShedsTheOldestOrRefuses) {
  zmq::context_t context(1);
  {
    Collector collector;
    DispatcherOptions options = FastDispatcher(UniqueInproc("shed"), collector);
    options.max_queued_jobs = 4;
    auto dispatcher = Dispatcher::Start(options, &context);
    ASSERT_TRUE(dispatcher.ok());
    for (int t = 0; t < 10; ++t) ASSERT_TRUE((*dispatcher)->Submit(MakeJob(t)).ok());
    ASSERT_TRUE(collector.WaitForCount(6));
    for (const JobOutcome& o : collector.Snapshot()) {
      EXPECT_EQ(o.state, OutcomeState::kShed);
      EXPECT_LT(o.trigger_index.value(), 6) << "the oldest are shed";
      EXPECT_EQ(o.status.code(), StatusCode::kUnavailable);
    }
    DispatcherStats s = (*dispatcher)->stats();
    EXPECT_EQ(s.shed, 6);
    EXPECT_EQ(s.queued, 4u);
    EXPECT_EQ(s.submitted, 10);
    // Bad submissions are refused with a reason.
    EXPECT_EQ((*dispatcher)->Submit(MakeJob(8)).status().code(), StatusCode::kAlreadyExists);
    EXPECT_EQ((*dispatcher)->Submit(FrameSetJob{}).status().code(), StatusCode::kInvalidArgument);
    FrameSetJob mixed = MakeJob(20);
    mixed.frames[2].meta.trigger_index = TriggerIndex(21);
    EXPECT_EQ((*dispatcher)->Submit(std::move(mixed)).status().code(),
              StatusCode::kInvalidArgument);

    auto worker =
        Worker::Start(FastWorker(options.endpoint, "late"), MakeChecksumJobFunction(), &context);
    ASSERT_TRUE(worker.ok());
    ASSERT_TRUE((*dispatcher)->WaitUntilIdle(kLong));
    const auto outcomes = collector.Snapshot();
    ASSERT_EQ(outcomes.size(), 10u);
    for (std::size_t i = 6; i < 10; ++i) {
      EXPECT_EQ(outcomes[i].state, OutcomeState::kDone);
      EXPECT_GE(outcomes[i].trigger_index.value(), 6);
    }
    (*worker)->Stop();
    (*dispatcher)->Stop();
  }
  {
    Collector collector;
    DispatcherOptions options = FastDispatcher(UniqueInproc("refuse"), collector);
    options.max_queued_jobs = 4;
    options.when_full = QueueFullPolicy::kRefuse;
    auto dispatcher = Dispatcher::Start(options, &context);
    ASSERT_TRUE(dispatcher.ok());
    int refused = 0;
    for (int t = 0; t < 10; ++t) {
      auto id = (*dispatcher)->Submit(MakeJob(t));
      if (!id.ok()) {
        EXPECT_EQ(id.status().code(), StatusCode::kUnavailable);
        EXPECT_THAT(id.status().message(), HasSubstr("queue is full"));
        ++refused;
      }
    }
    EXPECT_EQ(refused, 6);
    EXPECT_EQ((*dispatcher)->stats().refused, 6);
    EXPECT_EQ((*dispatcher)->stats().shed, 0);
    (*dispatcher)->Stop();  // the four queued are cancelled, each delivered once
    const auto outcomes = collector.Snapshot();
    ASSERT_EQ(outcomes.size(), 4u);
    for (const JobOutcome& o : outcomes) EXPECT_EQ(o.state, OutcomeState::kCancelled);
    EXPECT_EQ((*dispatcher)->Submit(MakeJob(50)).status().code(), StatusCode::kFailedPrecondition);
  }
}

TEST(Dispatch, OutcomesCanBeDeliveredInTriggerOrder) {
  zmq::context_t context(1);
  Collector collector;
  DispatcherOptions options = FastDispatcher(UniqueInproc("order"), collector);
  options.order = DeliveryOrder::kTriggerIndex;
  auto dispatcher = Dispatcher::Start(options, &context);
  ASSERT_TRUE(dispatcher.ok());
  auto checksum = MakeChecksumJobFunction();
  // Later frame sets often finish first: compute time varies with the trigger.
  JobFunction uneven = [&](const FrameSetJob& job) {
    std::this_thread::sleep_for(
        std::chrono::milliseconds(8 * (3 - job.meta.trigger_index.value() % 4)));
    return checksum(job);
  };
  std::vector<std::unique_ptr<Worker>> workers;
  for (int i = 0; i < 3; ++i) {
    auto w =
        Worker::Start(FastWorker(options.endpoint, "order" + std::to_string(i)), uneven, &context);
    ASSERT_TRUE(w.ok());
    workers.push_back(std::move(*w));
  }
  ASSERT_TRUE(Eventually([&] { return (*dispatcher)->stats().workers_alive == 3; }));
  for (int t = 0; t < 30; ++t) ASSERT_TRUE((*dispatcher)->Submit(MakeJob(t)).ok());
  ASSERT_TRUE((*dispatcher)->WaitUntilIdle(kLong));
  ExpectAllDoneOnce(collector, 0, 30);
  const auto outcomes = collector.Snapshot();
  for (std::size_t i = 1; i < outcomes.size(); ++i)
    EXPECT_LT(outcomes[i - 1].trigger_index, outcomes[i].trigger_index);
  workers.clear();
  (*dispatcher)->Stop();
}

TEST(Dispatch, FailuresAreFinalAndAPoisonFrameSetIsAbandoned) {
  zmq::context_t context(1);
  Collector collector;
  DispatcherOptions options = FastDispatcher(UniqueInproc("poison"), collector);
  options.job_timeout = 200ms;
  options.max_attempts = 2;
  auto dispatcher = Dispatcher::Start(options, &context);
  ASSERT_TRUE(dispatcher.ok());
  Gate gate;
  auto checksum = MakeChecksumJobFunction();
  JobFunction fn = [&](const FrameSetJob& job) -> Result<JobResult> {
    if (job.meta.trigger_index == TriggerIndex(11))
      return DataLoss("camera 2's frame is torn \xff (bad bytes stay out of the JSON)");
    if (job.meta.trigger_index == TriggerIndex(13)) gate.Enter();  // hangs every worker
    return checksum(job);
  };
  std::vector<std::unique_ptr<Worker>> workers;
  for (int i = 0; i < 3; ++i) {
    auto w = Worker::Start(FastWorker(options.endpoint, "p" + std::to_string(i)), fn, &context);
    ASSERT_TRUE(w.ok());
    workers.push_back(std::move(*w));
  }
  ASSERT_TRUE(Eventually([&] { return (*dispatcher)->stats().workers_alive == 3; }));
  for (int t = 10; t < 17; ++t) ASSERT_TRUE((*dispatcher)->Submit(MakeJob(t)).ok());
  ASSERT_TRUE(collector.WaitForCount(7));  // the other five do not wait for the hung one
  ASSERT_TRUE(gate.WaitEntered(2));
  gate.Open();  // both workers that held it answer, late
  ASSERT_TRUE(Eventually([&] { return (*dispatcher)->stats().duplicates == 2; }));
  ASSERT_TRUE((*dispatcher)->WaitUntilIdle(kLong));
  const auto counts = collector.Counts();
  for (int t = 10; t < 17; ++t) EXPECT_EQ(counts.at(t), 1) << "trigger " << t;
  for (const JobOutcome& o : collector.Snapshot()) {
    if (o.trigger_index == TriggerIndex(11)) {
      EXPECT_EQ(o.state, OutcomeState::kFailed);
      EXPECT_EQ(o.status.code(), StatusCode::kDataLoss);
      EXPECT_THAT(o.status.message(), HasSubstr("torn ?"));
      EXPECT_EQ(o.attempts, 1) << "a failure is not retried";
    } else if (o.trigger_index == TriggerIndex(13)) {
      EXPECT_EQ(o.state, OutcomeState::kAbandoned);
      EXPECT_EQ(o.attempts, 2);
    } else {
      EXPECT_EQ(o.state, OutcomeState::kDone);
    }
  }
  const DispatcherStats s = (*dispatcher)->stats();
  EXPECT_EQ(s.failed, 1);
  EXPECT_EQ(s.abandoned, 1);
  EXPECT_EQ(s.completed, 5);
  EXPECT_EQ(s.workers_lost, 0) << "a job timeout does not make a live worker dead";
  workers.clear();
  (*dispatcher)->Stop();
}

TEST(Dispatch, StoppingWorkerFinishesItsFrameSetOrHandsItBack) {
  zmq::context_t context(1);
  Collector collector;
  DispatcherOptions options = FastDispatcher(UniqueInproc("stop"), collector);
  auto dispatcher = Dispatcher::Start(options, &context);
  ASSERT_TRUE(dispatcher.ok());
  auto checksum = MakeChecksumJobFunction();
  {
    // Finishes: Stop() waits for the frame set it holds and its acknowledgement.
    Gate entered;
    entered.Open();
    auto a = Worker::Start(
        FastWorker(options.endpoint, "finisher"),
        [&](const FrameSetJob& job) {
          entered.Enter();
          std::this_thread::sleep_for(200ms);
          return checksum(job);
        },
        &context);
    ASSERT_TRUE(a.ok());
    ASSERT_TRUE((*dispatcher)->Submit(MakeJob(1)).ok());
    ASSERT_TRUE(entered.WaitEntered(1));
    (*a)->Stop();
    EXPECT_EQ((*a)->stats().completed, 1);
    EXPECT_EQ((*a)->stats().state, "stopped");
    ASSERT_TRUE((*dispatcher)->WaitUntilIdle(kLong));
    ASSERT_EQ(collector.Snapshot().size(), 1u);
    EXPECT_EQ(collector.Snapshot()[0].state, OutcomeState::kDone);
    EXPECT_THAT(collector.Snapshot()[0].worker, StartsWith("finisher@"));
    EXPECT_TRUE(Eventually([&] { return (*dispatcher)->stats().workers_alive == 0; }));
  }
  {
    // Hands back: the frame set takes longer than the drain timeout; another worker does it.
    Gate gate;
    WorkerOptions wo = FastWorker(options.endpoint, "quitter");
    wo.drain_timeout = 50ms;
    auto a = Worker::Start(
        wo,
        [&](const FrameSetJob& job) {
          gate.Enter();
          return checksum(job);
        },
        &context);
    ASSERT_TRUE(a.ok());
    ASSERT_TRUE((*dispatcher)->Submit(MakeJob(2)).ok());
    ASSERT_TRUE(gate.WaitEntered(1));
    auto b = Worker::Start(FastWorker(options.endpoint, "stayer"), checksum, &context);
    ASSERT_TRUE(b.ok());
    std::thread stopping([&] { (*a)->Stop(); });  // returns once the job function does
    ASSERT_TRUE(collector.WaitForCount(2));
    EXPECT_EQ(collector.Snapshot()[1].state, OutcomeState::kDone);
    EXPECT_THAT(collector.Snapshot()[1].worker, StartsWith("stayer@"));
    gate.Open();
    stopping.join();
    EXPECT_EQ((*a)->stats().returned, 1);
    const DispatcherStats s = (*dispatcher)->stats();
    EXPECT_EQ(s.returned, 1);
    EXPECT_EQ(s.redispatched, 1);
    EXPECT_EQ(s.workers_lost, 0);
    (*b)->Stop();
  }
  (*dispatcher)->Stop();
  EXPECT_EQ(collector.Snapshot().size(), 2u);
}

TEST(Dispatch, OptionsAreValidated) {
  EXPECT_TRUE(DispatcherOptions().Validate().ok());
  EXPECT_TRUE(WorkerOptions().Validate().ok());
  DispatcherOptions d;
  d.endpoint = "http://x";
  EXPECT_FALSE(d.Validate().ok());
  d = DispatcherOptions();
  d.heartbeat_timeout = d.heartbeat_interval;
  EXPECT_FALSE(d.Validate().ok());
  d = DispatcherOptions();
  d.max_queued_jobs = 0;
  EXPECT_FALSE(d.Validate().ok());
  WorkerOptions w;
  w.name = "no spaces";
  EXPECT_FALSE(w.Validate().ok());
  w = WorkerOptions();
  w.prefetch = kMaxWorkerCredit;
  EXPECT_FALSE(w.Validate().ok());
  EXPECT_FALSE(Worker::Start(WorkerOptions(), nullptr).ok());
  DispatcherOptions taken;
  taken.endpoint = UniqueInproc("taken");
  zmq::context_t context(1);
  auto first = Dispatcher::Start(taken, &context);
  ASSERT_TRUE(first.ok());
  auto second = Dispatcher::Start(taken, &context);
  ASSERT_FALSE(second.ok());
  EXPECT_THAT(second.status().message(), HasSubstr("cannot bind"));
}

}  // namespace
}  // namespace ensemble::reconstruct
