// The coordinator's command-line clients: `paintbrush submit`, `watch`, `edits`, `cancel`.
#include <grpcpp/grpcpp.h>

#include <cstdio>
#include <filesystem>
#include <string>

#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/time/clock.h"
#include "common/atomic_file.h"
#include "common/grpc_security.h"
#include "common/progress.h"
#include "paintbrush/v1/coordinator.grpc.pb.h"
#include "tools/cli/args.h"
#include "tools/cli/commands.h"
#include "tools/cli/edit_flags.h"

namespace pb::cli {
namespace {

namespace fs = std::filesystem;
namespace v1 = paintbrush::v1;

constexpr int kMaxMessageBytes = 1024 << 20;

int Fail(const std::string& command, int code, const absl::Status& status) {
  std::fprintf(stderr, "paintbrush %s: %s\n", command.c_str(),
               std::string(status.message()).c_str());
  return code;
}

// A channel to the coordinator, and the bearer token every call carries.
struct Coordinator {
  std::string target;
  std::string token;
  std::shared_ptr<grpc::Channel> channel;
  std::unique_ptr<v1::EditService::Stub> stub;

  void Authorize(grpc::ClientContext& context) const {
    if (!token.empty()) context.AddMetadata(kAuthorizationMetadata, BearerValue(token));
  }

  // A call's status, the coordinator named. A deadline that passed while the channel never
  // connected says so: nothing answers at the address (calls wait for a coordinator to come up).
  absl::Status FromCall(const grpc::Status& s) const {
    if (s.ok()) return absl::OkStatus();
    const grpc_connectivity_state state = channel->GetState(/*try_to_connect=*/false);
    if (s.error_code() == grpc::StatusCode::DEADLINE_EXCEEDED &&
        (state == GRPC_CHANNEL_TRANSIENT_FAILURE || state == GRPC_CHANNEL_CONNECTING || state == GRPC_CHANNEL_IDLE))
      return absl::UnavailableError(absl::StrCat(
          "coordinator ", target, ": could not connect before the deadline (--timeout-seconds): nothing answers at "
          "that address (refused or unreachable); is the coordinator running, and is --coordinator right?"));
    return absl::Status(absl::StatusCode(int(s.error_code())), absl::StrCat("coordinator ", target, ": ", s.error_message()));
  }
};

// From the client flags; errors are the flags' (exit 2).
absl::StatusOr<Coordinator> Connect(const Args& flags) {
  Coordinator coordinator;
  coordinator.target = flags.Get("coordinator");
  ASSIGN_OR_RETURN(coordinator.token, ClientToken(flags));
  ASSIGN_OR_RETURN(const TlsOptions tls, ClientTlsFromFlags(flags));
  if (!coordinator.token.empty() && !tls.enabled())
    std::fprintf(stderr,
                 "WARNING: sending the bearer token in plaintext (no --tls-ca); anyone on the path "
                 "can read it\n");
  grpc::ChannelArguments args;
  args.SetMaxReceiveMessageSize(kMaxMessageBytes);
  args.SetMaxSendMessageSize(kMaxMessageBytes);
  ASSIGN_OR_RETURN(coordinator.channel, MakeChannel(coordinator.target, tls, std::move(args)));
  coordinator.stub = v1::EditService::NewStub(coordinator.channel);
  return coordinator;
}

void AddClientFlags(Args& args) {
  args.Value("coordinator", "ADDR", "the coordinator, host:port or dns:///name:port",
             "127.0.0.1:50050")
      .Value("timeout-seconds", "S", "deadline of each call (Watch: of reconnecting)", "60")
      .Value(
          "token-file", "FILE",
          absl::StrCat("send the first bearer token in FILE (default: $", kTokenEnvironment, ")"));
  AddClientTlsFlags(args);
}

const char* StateName(v1::EditState s) {
  switch (s) {
    case v1::QUEUED:
      return "queued";
    case v1::RUNNING:
      return "running";
    case v1::SUCCEEDED:
      return "succeeded";
    case v1::FAILED:
      return "failed";
    case v1::CANCELLED:
      return "cancelled";
    default:
      return "unknown";
  }
}

bool Terminal(v1::EditState s) {
  return s == v1::SUCCEEDED || s == v1::FAILED || s == v1::CANCELLED;
}

// Follows the edit until it ends, drawing a progress bar; reconnects (a restarted
// coordinator, a dropped link) until `reconnect` passes without an answer.
absl::StatusOr<v1::EditStatus> Follow(const Coordinator& coordinator, const std::string& id,
                                      bool bar, absl::Duration reconnect) {
  std::unique_ptr<ProgressBar> progress;
  v1::EditStatus last;
  absl::Time give_up = absl::Now() + reconnect;
  absl::Duration backoff = absl::Milliseconds(100);
  while (true) {
    grpc::ClientContext context;
    context.set_wait_for_ready(true);
    coordinator.Authorize(context);
    v1::WatchRequest request;
    request.set_edit_id(id);
    auto reader = coordinator.stub->Watch(&context, request);
    v1::EditStatus status;
    while (reader->Read(&status)) {
      give_up = absl::Now() + reconnect;
      backoff = absl::Milliseconds(100);
      last = status;
      if (bar && progress == nullptr && status.total_steps() > 0)
        progress = std::make_unique<ProgressBar>(id, status.total_steps(), status.step());
      if (progress != nullptr) {
        std::string text = StateName(status.state());
        for (int i = 0; i < status.losses_size(); ++i)
          absl::StrAppendFormat(&text, " s%d=%.4g", i + 1, status.losses(i));
        if (status.attempts() > 1) absl::StrAppend(&text, " attempt ", status.attempts());
        progress->Update(status.step(), text);
      }
      if (Terminal(status.state())) {
        context.TryCancel();
        reader->Finish();
        if (progress != nullptr) std::fprintf(stderr, "\n");
        return last;
      }
    }
    const grpc::Status end = reader->Finish();
    const bool retry = end.ok() || end.error_code() == grpc::StatusCode::UNAVAILABLE ||
                       end.error_code() == grpc::StatusCode::DEADLINE_EXCEEDED ||
                       end.error_code() == grpc::StatusCode::CANCELLED;
    if (!retry) return coordinator.FromCall(end);
    if (absl::Now() > give_up)
      return absl::UnavailableError(
          absl::StrCat("coordinator ", coordinator.target, ": no answer for ",
                       absl::FormatDuration(reconnect), ": ", end.error_message()));
    absl::SleepFor(backoff);
    backoff = std::min(backoff * 2, absl::Seconds(2));
  }
}

// Writes a succeeded edit's files into `out` (each atomically).
absl::Status FetchOutputs(const Coordinator& coordinator, const std::string& id,
                          const std::string& out, absl::Duration timeout) {
  const std::string& target = coordinator.target;
  grpc::ClientContext context;
  context.set_deadline(absl::ToChronoTime(absl::Now() + timeout));
  context.set_wait_for_ready(true);
  coordinator.Authorize(context);
  v1::GetRequest request;
  request.set_edit_id(id);
  request.set_include_files(true);
  v1::GetResponse response;
  RETURN_IF_ERROR(coordinator.FromCall(coordinator.stub->Get(&context, request, &response)));
  RETURN_IF_ERROR(EnsureWritableDir(out));
  for (const v1::File& f : response.files()) {
    if (f.name().empty() || f.name().find('/') != std::string::npos || f.name() == "..")
      return absl::InternalError(
          absl::StrCat("coordinator ", target, ": refusing file name \"", f.name(), "\""));
    RETURN_IF_ERROR(WriteFileAtomic((fs::path(out) / f.name()).string(), f.data()));
  }
  std::printf("wrote %d files to %s\n", response.files_size(), out.c_str());
  return absl::OkStatus();
}

int Finished(const std::string& command, const v1::EditStatus& s) {
  std::printf("%s %s: %d/%d steps%s%s\n", s.edit_id().c_str(), StateName(s.state()), s.step(),
              s.total_steps(), s.error().empty() ? "" : ": ", s.error().c_str());
  return s.state() == v1::SUCCEEDED ? 0 : 1;
}

}  // namespace

int SubmitCommand(int argc, char** argv) {
  Args args(
      "submit",
      "Sends one edit to a coordinator (the same edit flags as `paintbrush edit`); prints its id.\n"
      "With --wait it follows the edit with a progress bar, and with --out DIR writes the\n"
      "same output files as `paintbrush edit`.");
  AddEditFlags(args, /*local=*/false);
  AddClientFlags(args);
  args.Value("edit-id", "ID",
             "choose the id ([a-z0-9-]); submitting it again returns the same edit")
      .Value("output-name", "PATH",
             "also have the coordinator copy the results to <data>/outputs/PATH")
      .Switch("wait", "follow the edit until it ends; exit 0 only if it succeeded")
      .Value("out", "DIR", "with --wait: write the result files here")
      .Switch("quiet", "no progress bar");
  if (absl::Status st = args.Parse(argc, argv); !st.ok()) return Fail("submit", 2, st);
  if (args.help()) {
    std::printf("%s", args.Usage().c_str());
    return 0;
  }
  EditConfig config;
  if (absl::Status st = BuildEditConfig(args, config); !st.ok()) return Fail("submit", 2, st);
  if (absl::Status st = ValidateEditConfig(config); !st.ok()) return Fail("submit", 2, st);
  if (args.Has("out") && !args.On("wait"))
    return Fail("submit", 2, absl::InvalidArgumentError("--out needs --wait"));
  auto timeout_s = args.GetInt("timeout-seconds", 1, 86400);
  if (!timeout_s.ok()) return Fail("submit", 2, timeout_s.status());
  const absl::Duration timeout = absl::Seconds(*timeout_s);

  v1::SubmitRequest request;
  request.set_edit_id(args.Get("edit-id"));
  request.set_output_name(args.Get("output-name"));
  if (!absl::StartsWith(config.mesh, "builtin:")) {
    auto bytes = ReadFile(config.mesh);
    if (!bytes.ok()) return Fail("submit", 2, bytes.status());
    request.mutable_spec()->set_mesh(*bytes);
    request.mutable_spec()->set_mesh_name(fs::path(config.mesh).filename().string());
  }
  request.mutable_spec()->set_config_json(EditConfigToJson(config));

  absl::StatusOr<Coordinator> coordinator = Connect(args);
  if (!coordinator.ok()) return Fail("submit", 2, coordinator.status());
  v1::SubmitResponse response;
  {
    grpc::ClientContext context;
    context.set_deadline(absl::ToChronoTime(absl::Now() + timeout));
    context.set_wait_for_ready(true);
    coordinator->Authorize(context);
    if (absl::Status st =
            coordinator->FromCall(coordinator->stub->Submit(&context, request, &response));
        !st.ok())
      return Fail("submit", absl::IsInvalidArgument(st) || absl::IsAlreadyExists(st) ? 2 : 1, st);
  }
  const std::string id = response.status().edit_id();
  std::printf("submitted %s\n", id.c_str());
  std::fflush(stdout);
  if (!args.On("wait")) return 0;
  auto end = Follow(*coordinator, id, !args.On("quiet"), timeout);
  if (!end.ok()) return Fail("submit", 1, end.status());
  if (end->state() == v1::SUCCEEDED && args.Has("out"))
    if (absl::Status st = FetchOutputs(*coordinator, id, args.Get("out"), timeout); !st.ok())
      return Fail("submit", 1, st);
  return Finished("submit", *end);
}

int WatchCommand(int argc, char** argv) {
  Args args(
      "watch",
      "Follows an edit on a coordinator with a progress bar until it ends (paintbrush watch ID);\n"
      "exit 0 only if it succeeded. With --out DIR writes its result files there.");
  AddClientFlags(args);
  args.Value("out", "DIR", "write the result files here once it succeeded")
      .Switch("quiet", "no progress bar");
  const bool has_id = argc >= 3 && argv[2][0] != '-';
  if (absl::Status st = args.Parse(argc, argv, has_id ? 3 : 2); !st.ok())
    return Fail("watch", 2, st);
  if (args.help() || !has_id) {
    std::printf("usage: paintbrush watch ID [flags]\n\n%s", args.Usage().c_str());
    return args.help() ? 0 : 2;
  }
  auto timeout_s = args.GetInt("timeout-seconds", 1, 86400);
  if (!timeout_s.ok()) return Fail("watch", 2, timeout_s.status());
  const std::string id = argv[2];
  absl::StatusOr<Coordinator> coordinator = Connect(args);
  if (!coordinator.ok()) return Fail("watch", 2, coordinator.status());
  auto end = Follow(*coordinator, id, !args.On("quiet"), absl::Seconds(*timeout_s));
  if (!end.ok()) return Fail("watch", absl::IsNotFound(end.status()) ? 2 : 1, end.status());
  if (end->state() == v1::SUCCEEDED && args.Has("out"))
    if (absl::Status st =
            FetchOutputs(*coordinator, id, args.Get("out"), absl::Seconds(*timeout_s));
        !st.ok())
      return Fail("watch", 1, st);
  return Finished("watch", *end);
}

int EditsCommand(int argc, char** argv) {
  Args args("edits", "Lists a coordinator's edits, newest first.");
  AddClientFlags(args);
  args.Value("state", "STATE", "only queued, running, succeeded, failed or cancelled edits")
      .Value("limit", "N", "at most this many", "100");
  if (absl::Status st = args.Parse(argc, argv); !st.ok()) return Fail("edits", 2, st);
  if (args.help()) {
    std::printf("%s", args.Usage().c_str());
    return 0;
  }
  v1::ListRequest request;
  if (args.Has("state")) {
    v1::EditState state;
    const std::string upper = absl::AsciiStrToUpper(args.Get("state"));
    if (!v1::EditState_Parse(upper, &state) || state == v1::EDIT_STATE_UNSPECIFIED)
      return Fail("edits", 2,
                  absl::InvalidArgumentError(
                      absl::StrCat("--state: unknown state \"", args.Get("state"), "\"")));
    request.set_state(state);
  }
  auto limit = args.GetInt("limit", 1, 1000000);
  auto timeout_s = args.GetInt("timeout-seconds", 1, 86400);
  if (!limit.ok()) return Fail("edits", 2, limit.status());
  if (!timeout_s.ok()) return Fail("edits", 2, timeout_s.status());
  absl::StatusOr<Coordinator> coordinator = Connect(args);
  if (!coordinator.ok()) return Fail("edits", 2, coordinator.status());
  std::printf("%-24s %-10s %13s %9s %-8s %s\n", "ID", "STATE", "STEP", "ETA", "ATTEMPTS", "PROMPT");
  int shown = 0;
  while (shown < *limit) {
    request.set_page_size(std::min(1000, *limit - shown));
    grpc::ClientContext context;
    context.set_deadline(absl::ToChronoTime(absl::Now() + absl::Seconds(*timeout_s)));
    coordinator->Authorize(context);
    v1::ListResponse response;
    if (absl::Status st =
            coordinator->FromCall(coordinator->stub->List(&context, request, &response));
        !st.ok())
      return Fail("edits", 1, st);
    for (const v1::EditStatus& e : response.edits()) {
      const std::string eta =
          e.eta_seconds() >= 0 && !Terminal(e.state()) ? FormatDuration(e.eta_seconds()) : "-";
      std::printf("%-24s %-10s %6d/%-6d %9s %-8d %s\n", e.edit_id().c_str(), StateName(e.state()),
                  e.step(), e.total_steps(), eta.c_str(), e.attempts(), e.prompt().c_str());
      ++shown;
    }
    if (response.next_page_token().empty()) break;
    request.set_page_token(response.next_page_token());
  }
  return 0;
}

int CancelCommand(int argc, char** argv) {
  Args args("cancel",
            "Cancels an edit on a coordinator (paintbrush cancel ID): a queued one at once, a "
            "running one\n"
            "after its current step.");
  AddClientFlags(args);
  const bool has_id = argc >= 3 && argv[2][0] != '-';
  if (absl::Status st = args.Parse(argc, argv, has_id ? 3 : 2); !st.ok())
    return Fail("cancel", 2, st);
  if (args.help() || !has_id) {
    std::printf("usage: paintbrush cancel ID [flags]\n\n%s", args.Usage().c_str());
    return args.help() ? 0 : 2;
  }
  auto timeout_s = args.GetInt("timeout-seconds", 1, 86400);
  if (!timeout_s.ok()) return Fail("cancel", 2, timeout_s.status());
  absl::StatusOr<Coordinator> coordinator = Connect(args);
  if (!coordinator.ok()) return Fail("cancel", 2, coordinator.status());
  grpc::ClientContext context;
  context.set_deadline(absl::ToChronoTime(absl::Now() + absl::Seconds(*timeout_s)));
  coordinator->Authorize(context);
  v1::CancelRequest request;
  request.set_edit_id(argv[2]);
  v1::CancelResponse response;
  if (absl::Status st =
          coordinator->FromCall(coordinator->stub->Cancel(&context, request, &response));
      !st.ok())
    return Fail("cancel", absl::IsNotFound(st) ? 2 : 1, st);
  std::printf("%s %s\n", argv[2], StateName(response.status().state()));
  return 0;
}

}  // namespace pb::cli
