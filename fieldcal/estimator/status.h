// Status and StatusOr: how the library reports what the data or the user caused.
// The library never exits, aborts or prints; the apps turn a Status into one
// line on stderr and an exit code.
#pragma once

#include <optional>
#include <string>
#include <utility>

#include <glog/logging.h>

namespace fieldcal {

enum class StatusCode {
  kOk = 0,
  kInvalidInput,  ///< malformed file, bad option, too few samples, NaN, ...
  kDegenerate,    ///< data that cannot determine the calibration
  kFitFailed,     ///< a solver that did not converge, a non-ellipsoid
  kIoError,       ///< a file that cannot be read or written
  kCancelled,     ///< stopped on request (a cancel flag the caller set)
};

class Status {
 public:
  Status() = default;
  Status(StatusCode code, std::string message)
      : code_(code), message_(std::move(message)) {}
  static Status Ok() { return Status(); }

  bool ok() const { return code_ == StatusCode::kOk; }
  StatusCode code() const { return code_; }
  const std::string& message() const { return message_; }

 private:
  StatusCode code_ = StatusCode::kOk;
  std::string message_;
};

inline Status InvalidInput(std::string m) {
  return Status(StatusCode::kInvalidInput, std::move(m));
}
inline Status Degenerate(std::string m) {
  return Status(StatusCode::kDegenerate, std::move(m));
}
inline Status FitFailed(std::string m) {
  return Status(StatusCode::kFitFailed, std::move(m));
}
inline Status IoError(std::string m) {
  return Status(StatusCode::kIoError, std::move(m));
}
inline Status Cancelled(std::string m) {
  return Status(StatusCode::kCancelled, std::move(m));
}

// A value or the Status that explains why there is none.
template <typename T>
class StatusOr {
 public:
  StatusOr(T value) : value_(std::move(value)) {}  // NOLINT: implicit by design
  StatusOr(Status status) : status_(std::move(status)) {  // NOLINT
    CHECK(!status_.ok()) << "StatusOr built from an OK status without a value";
  }

  bool ok() const { return status_.ok(); }
  const Status& status() const { return status_; }
  const T& value() const& {
    CHECK(ok()) << status_.message();
    return *value_;
  }
  T& value() & {
    CHECK(ok()) << status_.message();
    return *value_;
  }
  T&& value() && {
    CHECK(ok()) << status_.message();
    return std::move(*value_);
  }
  const T& operator*() const& { return value(); }
  T& operator*() & { return value(); }
  const T* operator->() const { return &value(); }
  T* operator->() { return &value(); }

 private:
  Status status_;
  std::optional<T> value_;
};

}  // namespace fieldcal
