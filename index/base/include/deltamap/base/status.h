// Status and Result<T>: the error currency of every deltamap component.
//
// A Status is a code plus a human-readable message. Result<T> holds either a
// value or a non-OK Status. Both are cheap to move and carry no exceptions;
// adapters around throwing libraries (FLANN, Eigen allocation, std) catch at
// their edge and return a Status. Thread-compatible: distinct objects may be
// used from distinct threads.
#pragma once

#include <cassert>
#include <optional>
#include <string>
#include <utility>

namespace deltamap {

enum class StatusCode {
  kOk = 0,
  kInvalidArgument,      // malformed input: HTTP 400
  kUnprocessable,        // well-formed input with invalid content (wrong dim, NaN): HTTP 422
  kNotFound,             // HTTP 404
  kGone,                 // existed, and was deleted (a session's map): HTTP 410
  kAlreadyExists,        // HTTP 409
  kFailedPrecondition,   // wrong state (map building, sequence gap): HTTP 409
  kResourceExhausted,    // limits: HTTP 413 / 429
  kUnauthenticated,      // HTTP 401
  kPermissionDenied,     // HTTP 403
  kUnsupported,          // unsupported media type / dtype: HTTP 415
  kUnavailable,          // not ready / shutting down: HTTP 503
  kInsufficientStorage,  // a storage quota or the disk is full: HTTP 507
  kCorruption,           // damaged stored data: HTTP 500
  kInternal,             // bugs and library failures: HTTP 500
};

const char* StatusCodeName(StatusCode code);

class [[nodiscard]] Status {
 public:
  Status() = default;
  Status(StatusCode code, std::string message) : code_(code), message_(std::move(message)) {}

  static Status Ok() { return Status(); }
  static Status InvalidArgument(std::string m) { return {StatusCode::kInvalidArgument, std::move(m)}; }
  static Status NotFound(std::string m) { return {StatusCode::kNotFound, std::move(m)}; }
  static Status Gone(std::string m) { return {StatusCode::kGone, std::move(m)}; }
  static Status Unprocessable(std::string m) { return {StatusCode::kUnprocessable, std::move(m)}; }
  static Status Unauthenticated(std::string m) { return {StatusCode::kUnauthenticated, std::move(m)}; }
  static Status PermissionDenied(std::string m) { return {StatusCode::kPermissionDenied, std::move(m)}; }
  static Status AlreadyExists(std::string m) { return {StatusCode::kAlreadyExists, std::move(m)}; }
  static Status FailedPrecondition(std::string m) { return {StatusCode::kFailedPrecondition, std::move(m)}; }
  static Status ResourceExhausted(std::string m) { return {StatusCode::kResourceExhausted, std::move(m)}; }
  static Status Unsupported(std::string m) { return {StatusCode::kUnsupported, std::move(m)}; }
  static Status Unavailable(std::string m) { return {StatusCode::kUnavailable, std::move(m)}; }
  static Status InsufficientStorage(std::string m) { return {StatusCode::kInsufficientStorage, std::move(m)}; }
  static Status Corruption(std::string m) { return {StatusCode::kCorruption, std::move(m)}; }
  static Status Internal(std::string m) { return {StatusCode::kInternal, std::move(m)}; }

  bool ok() const { return code_ == StatusCode::kOk; }
  StatusCode code() const { return code_; }
  const std::string& message() const { return message_; }
  // "InvalidArgument: <message>", or "OK".
  std::string ToString() const;

 private:
  StatusCode code_ = StatusCode::kOk;
  std::string message_;
};

// Either a T or a non-OK Status. Accessing value() of an error is a
// programmer error (asserted).
template <typename T>
class [[nodiscard]] Result {
 public:
  Result(T value) : value_(std::move(value)) {}         // NOLINT: implicit by design
  Result(Status status) : status_(std::move(status)) {  // NOLINT
    assert(!status_.ok() && "Result built from an OK Status without a value");
    if (status_.ok()) status_ = Status::Internal("Result built from OK status without a value");
  }

  bool ok() const { return status_.ok(); }
  const Status& status() const { return status_; }

  T& value() & {
    assert(ok());
    return *value_;
  }
  const T& value() const& {
    assert(ok());
    return *value_;
  }
  T&& value() && {
    assert(ok());
    return std::move(*value_);
  }
  T* operator->() { return &value(); }
  const T* operator->() const { return &value(); }
  T& operator*() & { return value(); }
  const T& operator*() const& { return value(); }

 private:
  Status status_;
  std::optional<T> value_;
};

}  // namespace deltamap

#define DELTAMAP_CONCAT_INNER_(a, b) a##b
#define DELTAMAP_CONCAT_(a, b) DELTAMAP_CONCAT_INNER_(a, b)

// Returns from the enclosing function if `expr` (a Status) is not OK.
#define DELTAMAP_RETURN_IF_ERROR(expr)                   \
  do {                                                   \
    ::deltamap::Status deltamap_status_ = (expr);        \
    if (!deltamap_status_.ok()) return deltamap_status_; \
  } while (0)

// `lhs = value of rexpr` (a Result<T>), or returns its Status.
#define DELTAMAP_ASSIGN_OR_RETURN(lhs, rexpr) \
  DELTAMAP_ASSIGN_OR_RETURN_IMPL_(DELTAMAP_CONCAT_(deltamap_result_, __LINE__), lhs, rexpr)
#define DELTAMAP_ASSIGN_OR_RETURN_IMPL_(tmp, lhs, rexpr) \
  auto tmp = (rexpr);                                    \
  if (!tmp.ok()) return tmp.status();                    \
  lhs = std::move(tmp).value()
