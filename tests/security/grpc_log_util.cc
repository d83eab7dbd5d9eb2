#include "tests/security/grpc_log_util.h"

#include <grpc/support/log.h>

#include <cstdio>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/synchronization/mutex.h"

namespace pb::test {
namespace {

// One hook for the whole process (gRPC has no way back to its default printer): it prints as
// gRPC would and, while a GrpcLog lives, keeps the line.
absl::Mutex log_mutex(absl::kConstInit);
int recorders ABSL_GUARDED_BY(log_mutex) = 0;
std::string* recorded ABSL_GUARDED_BY(log_mutex) = nullptr;

void Record(gpr_log_func_args* args) {
  const char level = args->severity == GPR_LOG_SEVERITY_ERROR  ? 'E'
                     : args->severity == GPR_LOG_SEVERITY_INFO ? 'I'
                                                               : 'D';
  std::fprintf(stderr, "%c %s:%d] %s\n", level, args->file, args->line, args->message);
  absl::MutexLock lock(&log_mutex);
  if (recorders > 0) absl::StrAppend(recorded, args->message, "\n");
}

}  // namespace

GrpcLog::GrpcLog() {
  absl::MutexLock lock(&log_mutex);
  if (recorded == nullptr) {
    recorded = new std::string;
    gpr_set_log_function(Record);
  }
  if (recorders++ == 0) recorded->clear();
}

GrpcLog::~GrpcLog() {
  absl::MutexLock lock(&log_mutex);
  --recorders;
}

bool GrpcLog::AwaitLine(absl::string_view text, absl::Duration timeout) const {
  const auto logged = [text]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(log_mutex) {
    return absl::StrContains(*recorded, text);
  };
  absl::MutexLock lock(&log_mutex);
  return log_mutex.AwaitWithTimeout(absl::Condition(&logged), timeout);
}

std::string GrpcLog::Text() const {
  absl::MutexLock lock(&log_mutex);
  return *recorded;
}

}  // namespace pb::test
