// `paintbrush health`: one grpc.health.v1 Check of a server, for exec probes. The kubelet's own
// gRPC probes speak plaintext only, so a TLS (or mutual-TLS) server needs a client that can
// present the pod's certificates to report real readiness.
#include <grpcpp/grpcpp.h>

#include <cstdio>
#include <memory>
#include <string>

#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"
#include "absl/time/time.h"
#include "common/grpc_security.h"
#include "grpc/health/v1/health.grpc.pb.h"
#include "tools/cli/args.h"
#include "tools/cli/commands.h"
#include "tools/cli/edit_flags.h"

namespace pb::cli {
namespace {

namespace health = grpc::health::v1;

constexpr int kUnhealthy = 1;
constexpr int kBadFlags = 2;

int Fail(int code, const absl::Status& status) {
  std::fprintf(stderr, "paintbrush health: %s\n", std::string(status.message()).c_str());
  return code;
}

struct Probe {
  std::string address;
  std::string service;
  absl::Duration timeout;
  TlsOptions tls;
};

absl::StatusOr<Probe> ProbeFromFlags(const Args& args) {
  Probe probe;
  probe.address = args.Get("address");
  if (probe.address.empty())
    return absl::InvalidArgumentError("--address is required (HOST:PORT of the server)");
  probe.service = args.Get("service");
  ASSIGN_OR_RETURN(const int timeout_ms, args.GetInt("timeout-ms", 1, 600000));
  probe.timeout = absl::Milliseconds(timeout_ms);
  ASSIGN_OR_RETURN(probe.tls, ClientTlsFromFlags(args));
  return probe;
}

// "ADDRESS" or "ADDRESS SERVICE": what the answer is about.
std::string Subject(const Probe& probe) {
  return probe.service.empty() ? probe.address : absl::StrCat(probe.address, " ", probe.service);
}

// Where to look next for the usual failures of a probe.
std::string Hint(grpc::StatusCode code, const Probe& probe) {
  switch (code) {
    case grpc::StatusCode::UNAVAILABLE:
      return probe.tls.enabled()
                 ? " (nothing listening, a plaintext server, or the TLS handshake failed: check "
                   "--tls-ca, the client certificate and --tls-server-name)"
                 : " (nothing listening, or the server speaks TLS: pass --tls-ca)";
    case grpc::StatusCode::DEADLINE_EXCEEDED:
      return absl::StrCat(" (no answer within ", absl::FormatDuration(probe.timeout), ")");
    case grpc::StatusCode::NOT_FOUND:
      return absl::StrCat(" (the server reports no health for service \"", probe.service, "\")");
    default:
      return "";
  }
}

}  // namespace

int HealthCommand(int argc, char** argv) {
  Args args("health",
            "Asks a server for its grpc.health.v1 status once and prints it; exit 0 only for\n"
            "SERVING, 1 for any other status or a failed call, 2 for bad flags. Made for\n"
            "Kubernetes exec probes of TLS servers, which the kubelet's gRPC probes cannot reach.");
  args.Value("address", "HOST:PORT", "the server to ask, e.g. 127.0.0.1:50051")
      .Value("service", "NAME",
             "the service whose health to ask for, e.g. paintbrush.v1.Scorer; empty asks about "
             "the server as a whole")
      .Value("timeout-ms", "MS", "deadline of the call, connecting included", "1000");
  AddClientTlsFlags(args);
  if (absl::Status st = args.Parse(argc, argv); !st.ok()) return Fail(kBadFlags, st);
  if (args.help()) {
    std::printf("%s", args.Usage().c_str());
    return 0;
  }
  absl::StatusOr<Probe> probe = ProbeFromFlags(args);
  if (!probe.ok()) return Fail(kBadFlags, probe.status());
  absl::StatusOr<std::shared_ptr<grpc::Channel>> channel =
      MakeChannel(probe->address, probe->tls, grpc::ChannelArguments());
  if (!channel.ok()) return Fail(kBadFlags, channel.status());

  // No wait_for_ready: a server that cannot be reached fails the probe at once.
  grpc::ClientContext context;
  context.set_deadline(absl::ToChronoTime(absl::Now() + probe->timeout));
  health::HealthCheckRequest request;
  request.set_service(probe->service);
  health::HealthCheckResponse response;
  const grpc::Status status =
      health::Health::NewStub(*std::move(channel))->Check(&context, request, &response);
  if (!status.ok()) {
    const std::string code =
        absl::StatusCodeToString(static_cast<absl::StatusCode>(status.error_code()));
    std::fprintf(stderr, "paintbrush health: %s: %s: %s%s\n", Subject(*probe).c_str(), code.c_str(),
                 status.error_message().c_str(), Hint(status.error_code(), *probe).c_str());
    return kUnhealthy;
  }
  std::string name = health::HealthCheckResponse::ServingStatus_Name(response.status());
  if (name.empty()) name = absl::StrCat("status ", int(response.status()));  // newer than ours
  std::printf("%s: %s\n", Subject(*probe).c_str(), name.c_str());
  return response.status() == health::HealthCheckResponse::SERVING ? 0 : kUnhealthy;
}

}  // namespace pb::cli
