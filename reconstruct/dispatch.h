// Live work distribution: frame sets go to reconstruction worker processes (on this host or
// others) over ZeroMQ, results (meshes) come back, exactly once each, and are published.
//
//   Submit(frame set) ─► Dispatcher ══ ROUTER ◄─ tcp/ipc/inproc ─► DEALER ══ Worker ─► compute
//                          │   (socket thread)   READY JOB RESULT ACK ...  (socket    thread:
//                          │                                                 thread)  JobFunction
//                          ▼ delivery thread
//                     on_outcome(JobOutcome) and PUB "recon.output" (mesh bytes + stats, for the
//                     preview)
//
// The computation is a parameter: a job is one frame set (FrameSetJob), a result is bytes of
// some kind ("mesh/ply", "mesh/glb", ...) plus small JSON stats, and a worker runs whatever
// JobFunction it is given (the reconstruction pipeline; MakeChecksumJobFunction for tests).
//
// Guarantees:
//  - Submit() never blocks real-time capture: the queue of unassigned jobs is bounded; when it
//    is full the oldest unassigned job is shed (or the new one refused: QueueFullPolicy), and
//    both are counted.
//  - A job goes only to a worker that asked for work (READY carries credit: how many more jobs it
//    can hold). A job held by a worker that goes silent (no heartbeat within
//    `heartbeat_timeout`), whose connection is gone, or that holds it past `job_timeout`, is put
//    back at the front of the queue and dispatched again; never lost.
//  - The first RESULT for a job is accepted and acknowledged; every later one (a slow worker that
//    was presumed dead and answers late, a resend whose ACK was lost) is acknowledged, dropped
//    and counted: nothing is delivered twice.
//  - Every accepted Submit gets exactly one JobOutcome: done, failed (the worker's job function
//    returned an error), shed, abandoned (lost `max_attempts` times: a frame set that kills every
//    worker does not circulate forever) or cancelled (the dispatcher stopped first). Outcomes are
//    delivered in order of completion or, with DeliveryOrder::kTriggerIndex, in trigger order
//    (an outcome waits until no job of an earlier trigger is still outstanding).
//  - Nothing from the network is trusted: a malformed message is counted and dropped (the last
//    reason is kept in the stats), never a crash. Results of another dispatcher incarnation
//    (a restarted dispatcher) are told apart by a random session id and dropped.
//
// Wire protocol (version kProtocolVersion). Every message is one wire JSON message (core/wire.h:
// metadata part + JSON payload part; the subject names the message, the JSON carries "v": 1)
// followed by the data parts it announces:
//
//   worker → dispatcher
//     recon.ready      {v, worker: {name, host, pid}, credit: 0..64}            (+ 0 parts)
//                      registers (the first time) and grants `credit` more jobs; 0 registers a
//                      worker that is busy (reconnected while computing)
//     recon.heartbeat  {v}                                                      (+ 0 parts)
//     recon.result     {v, session, job, trigger_index, kind, bytes, crc32c, stats, compute_ms}
//                      + 1 part: the result bytes (exactly `bytes` long, CRC-32C `crc32c`)
//     recon.failed     {v, session, job, trigger_index, code, error}            (+ 0 parts)
//     recon.return     {v, session, job}: handed back unfinished (the worker stops, or was
//                      sent more than its credit)
//     recon.bye        {v}: the worker leaves; whatever it still holds is re-queued
//   dispatcher → worker
//     recon.heartbeat  {v}
//     recon.job        {v, session, job, trigger_index, frames: n, missing: [camera ids],
//                       attempt} + 2n parts: n wire frame messages (metadata, pixels), each of
//                       the job's trigger index
//     recon.ack        {v, session, job}: the result (or failure) is in; stop resending it
//     recon.reset      {v, reason}: the answer to a heartbeat or return from a worker it does not
//                      know (it restarted, or presumed the worker dead): the worker reconnects
//                      and sends READY again. Results are taken (or dropped) from anyone.
//   published (PUB)
//     recon.output     {v, job, trigger_index, worker, kind, bytes, crc32c, stats, attempts,
//                       compute_ms, latency_ms} + 1 part: the result bytes
//
// Threads: ZeroMQ sockets are not thread-safe, so each socket has one owning thread: the
// dispatcher's ROUTER its socket thread, its PUB the delivery thread, a worker's DEALER its
// socket thread (which keeps heartbeating while the compute thread runs the job function).
#pragma once

#include <chrono>
#include <cstdint>
#include <functional>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>
#include <zmq.hpp>

#include "core/frame.h"
#include "core/ids.h"
#include "core/status.h"

namespace ensemble::reconstruct {

constexpr int kProtocolVersion = 1;
constexpr std::size_t kMaxFramesPerJob = 256;
constexpr int kMaxWorkerCredit = 64;

struct JobIdTag {
  static constexpr const char* kPrefix = "job#";
};
// A job of one dispatcher incarnation, numbered from 1 in order of submission.
using JobId = StrongId<JobIdTag, std::uint64_t>;

// One frame set to reconstruct: the frames of one trigger, the cameras missing from it named.
struct FrameSetJob {
  FrameSetMeta meta;          // meta.present is rebuilt from the frames on the worker side
  std::vector<Frame> frames;  // at least one, at most kMaxFramesPerJob, all of meta's trigger

  Status Validate() const;
};

// What a job produced: `bytes` of a named kind, and small JSON stats (an object).
struct JobResult {
  // What `bytes` hold, 1..32 characters of [a-z0-9/._-]: "mesh/ply" (binary PLY), "mesh/glb"
  // (binary glTF), "test/crc32c" (MakeChecksumJobFunction).
  std::string kind;
  std::vector<std::uint8_t> bytes;
  nlohmann::json stats = nlohmann::json::object();  // nesting depth at most 8
};

// The computation a worker runs, on its compute thread, once per job.
using JobFunction = std::function<Result<JobResult>(const FrameSetJob&)>;

// What a worker process's job function is built from (`ensemble reconstruct worker`).
struct WorkerConfig {
  std::string name;  // the worker's name (WorkerOptions::name)
  int threads = 1;   // threads the job function may use

  Status Validate() const;
};

// A test job, not a reconstruction: the result is the CRC-32C of every frame's pixels, in frame
// order (kind "test/crc32c", 4 bytes little-endian per frame), stats {cameras, missing, pixels,
// trigger_index}. For exercising the distribution without the pipeline.
JobFunction MakeChecksumJobFunction();
// The bytes MakeChecksumJobFunction produces for `job` (for checking them).
std::vector<std::uint8_t> FrameChecksums(const FrameSetJob& job);

// ---------------------------------------------------------------------------------------------
// Dispatcher

enum class QueueFullPolicy {
  kShedOldest,  // the oldest unassigned job is dropped (outcome kShed); the new one is queued
  kRefuse,      // Submit() returns kUnavailable; nothing queued is touched
};

enum class DeliveryOrder {
  kCompletion,    // as soon as each job's outcome is known
  kTriggerIndex,  // in trigger order: waits for every outstanding job of an earlier trigger
};

enum class OutcomeState {
  kDone,       // the first result; `result` holds it
  kFailed,     // the worker's job function returned an error (`status`); not retried
  kShed,       // dropped from a full queue before any worker got it
  kAbandoned,  // lost with its worker `max_attempts` times
  kCancelled,  // the dispatcher stopped before it finished
};
std::string_view OutcomeStateName(OutcomeState state);

struct JobOutcome {
  JobId job;
  TriggerIndex trigger_index;
  OutcomeState state = OutcomeState::kDone;
  Status status;          // OK when done; else what happened
  JobResult result;       // when done
  std::string worker;     // "name@host:pid" of the worker whose result (or failure) it is
  int attempts = 0;       // how many times it was dispatched
  double compute_ms = 0;  // as the worker measured its job function
  double latency_ms = 0;  // from Submit() to the outcome
};

struct DispatcherOptions {
  // Where workers connect: the dispatcher binds it (tcp://*:5570, ipc://..., inproc://...).
  std::string endpoint = "ipc:///tmp/ensemble-reconstruct.ipc";
  // Where completed results are published (PUB, "recon.output"); empty: not published.
  std::string publish_endpoint;
  std::size_t max_queued_jobs = 8;  // unassigned jobs (re-queued ones included)
  QueueFullPolicy when_full = QueueFullPolicy::kShedOldest;
  DeliveryOrder order = DeliveryOrder::kCompletion;
  std::chrono::milliseconds heartbeat_interval{250};  // sent to every worker
  // A worker not heard from for this long is presumed dead; its jobs are dispatched again.
  std::chrono::milliseconds heartbeat_timeout{1000};
  // A job held this long by a worker that is still alive is dispatched again (0: never).
  std::chrono::milliseconds job_timeout{30000};
  int max_attempts = 3;  // dispatches lost (worker died, job_timeout) before it is abandoned
  std::size_t max_workers = 256;
  std::size_t max_result_bytes = 256u << 20;  // a larger result part disconnects its sender
  // Called once per accepted job, on the dispatcher's delivery thread (never on the socket
  // thread: it may take its time, later outcomes wait in order). May be empty.
  std::function<void(JobOutcome&&)> on_outcome;

  Status Validate() const;
};

struct WorkerReport {
  std::string name;  // "name@host:pid"
  bool alive = false;
  int in_flight = 0;
  int credit = 0;
  std::int64_t dispatched = 0;
  std::int64_t completed = 0;  // results accepted (first for their job)
  std::int64_t failed = 0;
  std::int64_t lost = 0;        // jobs re-queued because it went silent, vanished or timed out
  std::int64_t duplicates = 0;  // results it sent for jobs already done
};

struct DispatcherStats {
  std::int64_t submitted = 0;        // accepted by Submit()
  std::int64_t refused = 0;          // Submit() said no: the queue was full (kRefuse)
  std::int64_t shed = 0;             // dropped from a full queue (kShedOldest)
  std::int64_t dispatched = 0;       // JOB messages sent (first dispatches and re-dispatches)
  std::int64_t redispatched = 0;     // of those, jobs sent again after a loss or a return
  std::int64_t requeued = 0;         // jobs put back at the front (a worker lost, a timeout)
  std::int64_t returned = 0;         // handed back by a stopping worker
  std::int64_t completed = 0;        // outcomes kDone
  std::int64_t failed = 0;           // outcomes kFailed
  std::int64_t abandoned = 0;        // outcomes kAbandoned
  std::int64_t cancelled = 0;        // outcomes kCancelled
  std::int64_t duplicates = 0;       // results for jobs already finished: acknowledged, dropped
  std::int64_t stale = 0;            // results of another dispatcher session: acknowledged, dropped
  std::int64_t malformed = 0;        // messages that did not parse or made no sense: dropped
  std::int64_t workers_lost = 0;     // presumed dead or vanished
  std::int64_t published = 0;        // "recon.output" messages sent
  std::int64_t publish_dropped = 0;  // not sent: the PUB queue was full
  std::int64_t delivered = 0;        // outcomes handed to on_outcome (or dropped if none)
  std::size_t queued = 0;            // unassigned jobs now
  std::size_t in_flight = 0;         // jobs held by workers now
  std::size_t workers_alive = 0;
  std::string last_malformed;  // why the last malformed message was dropped
  // Every worker alive, then the most recent departed ones (at most 64).
  std::vector<WorkerReport> workers;
};
nlohmann::json ToJson(const DispatcherStats& stats);

class Dispatcher {
 public:
  // Binds the endpoints and starts the socket and delivery threads. `context`: the ZeroMQ
  // context to use (required for inproc endpoints shared with workers); null: its own.
  static Result<std::unique_ptr<Dispatcher>> Start(DispatcherOptions options,
                                                   zmq::context_t* context = nullptr);
  // Stops (Stop()) if still running.
  ~Dispatcher();
  Dispatcher(const Dispatcher&) = delete;
  Dispatcher& operator=(const Dispatcher&) = delete;

  // Queues one frame set; never blocks on workers. kInvalidArgument: a malformed job;
  // kAlreadyExists: a job of that trigger is still outstanding; kUnavailable: the queue is full
  // and the policy is kRefuse; kFailedPrecondition: stopped.
  Result<JobId> Submit(FrameSetJob job);

  // Waits until every accepted job's outcome has been delivered; false on timeout.
  bool WaitUntilIdle(std::chrono::milliseconds timeout);

  // Stops: outstanding jobs get outcome kCancelled, everything is delivered, threads joined.
  // Workers notice the silence and wait for a dispatcher again.
  void Stop();

  DispatcherStats stats() const;
  // The endpoint actually bound (tcp://*:0 resolved to its port), and the publish endpoint.
  const std::string& endpoint() const { return endpoint_; }
  const std::string& publish_endpoint() const { return publish_endpoint_; }
  // This incarnation's random session id (results of another one are dropped).
  std::uint64_t session() const { return session_; }

 private:
  struct Impl;
  Dispatcher() = default;
  std::unique_ptr<Impl> impl_;
  std::string endpoint_, publish_endpoint_;
  std::uint64_t session_ = 0;
};

// A result as published on the PUB endpoint ("recon.output").
struct PublishedOutput {
  JobId job;
  TriggerIndex trigger_index;
  std::string worker;
  JobResult result;
  int attempts = 0;
  double compute_ms = 0;
  double latency_ms = 0;
};
// Decodes one received "recon.output" message (all its parts, as received by a SUB socket).
// Anything malformed is an error.
Result<PublishedOutput> DecodePublishedOutput(std::span<const zmq::message_t> parts);

// ---------------------------------------------------------------------------------------------
// Worker

struct WorkerOptions {
  std::string endpoint = "ipc:///tmp/ensemble-reconstruct.ipc";  // the dispatcher's
  // Shown in the dispatcher's stats as "name@host:pid"; 1..64 characters of [A-Za-z0-9._-].
  std::string name = "worker";
  // Jobs received ahead of the one computing (hides the transfer of the next frame set).
  int prefetch = 0;
  std::chrono::milliseconds heartbeat_interval{250};
  // The dispatcher is presumed gone after this long without a word: reconnect, READY again.
  std::chrono::milliseconds dispatcher_timeout{2000};
  std::chrono::milliseconds ack_timeout{1000};  // a result not acknowledged is sent again
  // Stop(): how long the job being computed may take to finish before it is handed back.
  std::chrono::milliseconds drain_timeout{10000};
  std::size_t max_job_bytes = 1u << 30;  // a larger frame part disconnects the dispatcher

  Status Validate() const;
};

struct WorkerStats {
  bool connected = false;  // heard from a dispatcher within dispatcher_timeout
  std::int64_t jobs_received = 0;
  std::int64_t completed = 0;       // results acknowledged
  std::int64_t failed = 0;          // the job function returned an error (reported)
  std::int64_t results_sent = 0;    // RESULT/FAILED messages, resends included
  std::int64_t results_resent = 0;  // sent again: no ACK within ack_timeout, or reconnected
  std::int64_t returned = 0;        // jobs handed back (stopping, or more than its credit)
  std::int64_t dropped = 0;         // jobs queued but not started, dropped on a reset/reconnect
  std::int64_t malformed = 0;       // messages that did not parse: dropped
  std::int64_t reconnects = 0;      // new connections after a silent dispatcher or a reset
  std::int64_t resets = 0;          // "recon.reset" received
  std::string last_malformed;
  std::string state;  // "connecting", "connected", "no dispatcher for 3.2 s", "stopped"
};

class Worker {
 public:
  // Connects (a dispatcher need not be up yet: it keeps retrying) and starts the socket and
  // compute threads. `context`: as for Dispatcher::Start.
  static Result<std::unique_ptr<Worker>> Start(WorkerOptions options, JobFunction job,
                                               zmq::context_t* context = nullptr);
  ~Worker();  // Stop()
  Worker(const Worker&) = delete;
  Worker& operator=(const Worker&) = delete;

  // Takes no more jobs, hands back the ones not started, lets the one computing finish (up to
  // drain_timeout, then hands it back too), waits for its ACK, says bye, joins the threads.
  // The job function itself is never interrupted: Stop() returns after it does.
  void Stop();

  WorkerStats stats() const;
  // "name@host:pid", as the dispatcher shows it.
  const std::string& display_name() const { return display_name_; }

 private:
  struct Impl;
  Worker() = default;
  std::unique_ptr<Impl> impl_;
  std::string display_name_;
};

}  // namespace ensemble::reconstruct
