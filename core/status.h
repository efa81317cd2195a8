// Status and Result<T>: the error values that cross module, thread and socket boundaries.
//
// Anything a user, a file, a camera or the network can get wrong returns a Status (or a Result<T>
// carrying either a value or a Status) whose message says what was wrong, where, and what to do.
// Invariants of the code itself are checked with ENSEMBLE_CHECK, which aborts with a message.
#pragma once

#include <cstdlib>
#include <optional>
#include <sstream>
#include <string>
#include <string_view>
#include <utility>
#include <variant>

namespace ensemble {

enum class StatusCode {
  kOk = 0,
  kInvalidArgument,     // the caller's input (a config, a flag, a message) is malformed
  kNotFound,            // a file, a camera or a key does not exist
  kAlreadyExists,       // something that must be new is not (an output directory, an id)
  kOutOfRange,          // a value or index outside what is allowed
  kFailedPrecondition,  // the system is not in a state where this can run
  kUnavailable,         // a device or endpoint cannot be reached now; retrying may help
  kDeadlineExceeded,    // a timeout
  kDataLoss,            // corrupt or truncated data (a checksum mismatch, a torn frame)
  kIoError,             // the operating system refused a read or a write
  kCancelled,           // the user or a signal stopped the work
  kUnimplemented,       // the build or the device lacks this feature
  kInternal,            // a bug: an invariant broke somewhere it should not have
};

std::string_view StatusCodeName(StatusCode code);

class [[nodiscard]] Status {
 public:
  Status() = default;
  Status(StatusCode code, std::string message) : code_(code), message_(std::move(message)) {}

  static Status Ok() { return Status(); }

  bool ok() const { return code_ == StatusCode::kOk; }
  StatusCode code() const { return code_; }
  const std::string& message() const { return message_; }

  // "InvalidArgument: studio.yaml:4:3: unknown key 'fpz' ...".
  std::string ToString() const;

  // Prefixes the message with context ("while reading take.json: ..."); keeps the code.
  Status WithContext(std::string_view context) const;

  friend bool operator==(const Status& a, const Status& b) {
    return a.code_ == b.code_ && a.message_ == b.message_;
  }

 private:
  StatusCode code_ = StatusCode::kOk;
  std::string message_;
};

inline Status InvalidArgument(std::string message) {
  return {StatusCode::kInvalidArgument, std::move(message)};
}
inline Status NotFound(std::string message) {
  return {StatusCode::kNotFound, std::move(message)};
}
inline Status OutOfRange(std::string message) {
  return {StatusCode::kOutOfRange, std::move(message)};
}
inline Status FailedPrecondition(std::string message) {
  return {StatusCode::kFailedPrecondition, std::move(message)};
}
inline Status Unavailable(std::string message) {
  return {StatusCode::kUnavailable, std::move(message)};
}
inline Status DeadlineExceeded(std::string message) {
  return {StatusCode::kDeadlineExceeded, std::move(message)};
}
inline Status DataLoss(std::string message) {
  return {StatusCode::kDataLoss, std::move(message)};
}
inline Status IoError(std::string message) {
  return {StatusCode::kIoError, std::move(message)};
}
inline Status Internal(std::string message) {
  return {StatusCode::kInternal, std::move(message)};
}

// A value or the Status that explains why there is none (std::expected is C++23; we build C++20).
template <typename T>
class [[nodiscard]] Result {
 public:
  Result(T value) : storage_(std::move(value)) {}        // NOLINT(google-explicit-constructor)
  Result(Status status) : storage_(std::move(status)) {  // NOLINT(google-explicit-constructor)
    if (std::get<Status>(storage_).ok()) {
      storage_ = Status(StatusCode::kInternal, "Result constructed from an OK status");
    }
  }

  bool ok() const { return std::holds_alternative<T>(storage_); }
  explicit operator bool() const { return ok(); }

  // The error; an OK status when a value is held.
  Status status() const { return ok() ? Status::Ok() : std::get<Status>(storage_); }

  // Accessing the value of an error result is a bug: it aborts with the error's message.
  T& value() & { return CheckedValue(); }
  const T& value() const& { return const_cast<Result*>(this)->CheckedValue(); }
  T&& value() && { return std::move(CheckedValue()); }
  T& operator*() & { return value(); }
  const T& operator*() const& { return value(); }
  T* operator->() { return &value(); }
  const T* operator->() const { return &value(); }

  T value_or(T fallback) const { return ok() ? std::get<T>(storage_) : std::move(fallback); }

 private:
  T& CheckedValue();
  std::variant<T, Status> storage_;
};

namespace internal {
[[noreturn]] void CheckFailed(const char* file, int line, const char* condition,
                              const std::string& message);
}  // namespace internal

template <typename T>
T& Result<T>::CheckedValue() {
  if (!ok()) {
    internal::CheckFailed(__FILE__, __LINE__, "Result::ok()",
                          std::get<Status>(storage_).ToString());
  }
  return std::get<T>(storage_);
}

}  // namespace ensemble

// Aborts with file, line and message when an invariant of the code does not hold.
// Never for user input: that returns a Status.
#define ENSEMBLE_CHECK(condition, ...)                                                    \
  do {                                                                                    \
    if (!(condition)) {                                                                   \
      ::ensemble::internal::CheckFailed(__FILE__, __LINE__, #condition,                   \
                                        ::ensemble::internal::CheckMessage(__VA_ARGS__)); \
    }                                                                                     \
  } while (false)

namespace ensemble::internal {
inline std::string CheckMessage() {
  return {};
}
template <typename... Args>
std::string CheckMessage(const Args&... args) {
  std::ostringstream out;
  (out << ... << args);
  return out.str();
}
}  // namespace ensemble::internal

#define ENSEMBLE_CONCAT_INNER(a, b) a##b
#define ENSEMBLE_CONCAT(a, b) ENSEMBLE_CONCAT_INNER(a, b)

// Returns the Status from the enclosing function when `expr` is not OK.
#define ENSEMBLE_RETURN_IF_ERROR(expr)                   \
  do {                                                   \
    ::ensemble::Status ensemble_status_ = (expr);        \
    if (!ensemble_status_.ok()) return ensemble_status_; \
  } while (false)

// `ENSEMBLE_ASSIGN_OR_RETURN(auto x, MakeX());` binds the value or returns the error.
#define ENSEMBLE_ASSIGN_OR_RETURN(lhs, expr) \
  ENSEMBLE_ASSIGN_OR_RETURN_IMPL(ENSEMBLE_CONCAT(ensemble_result_, __LINE__), lhs, expr)
#define ENSEMBLE_ASSIGN_OR_RETURN_IMPL(tmp, lhs, expr) \
  auto tmp = (expr);                                   \
  if (!tmp.ok()) return tmp.status();                  \
  lhs = std::move(tmp).value()
