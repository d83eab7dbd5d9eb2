/** @file edit_flags.h
 *  @brief Flags several subcommands share: those that define an edit (`paintbrush edit` runs
 *  it here, `paintbrush submit` sends it to a coordinator, so both accept the same edit), and
 *  the security flags (TLS of servers and clients, bearer tokens), the same on every process. */
#pragma once

#include <map>
#include <string>
#include <vector>

#include "common/grpc_security.h"
#include "common/grpc_server.h"
#include "coordinator/edit_config.h"
#include "tools/cli/args.h"

namespace pb::cli {

/// Declares the edit flags; `local` adds the scorer choice (--scorer, --stage1, --stage2),
/// which a coordinator decides for itself.
void AddEditFlags(Args& args, bool local);
/// The names AddEditFlags declared (for "cannot be combined with" checks).
const std::vector<std::string>& EditFlagNames();
/// The environment variable that names DeepFloyd IF's TorchScript folders (DIR/stage1, DIR/stage2)
/// without --if-models.
inline constexpr char kIfModelsEnvironment[] = "PB_IF_MODELS";
/// The preset an edit gets on DeepFloyd IF when neither --preset nor --scorer is given.
inline constexpr char kIfPreset[] = "paper-hashgrid";

/// What an edit is scored by when no preset is named: DeepFloyd IF (torchscript, the paper's
/// settings) when --if-models or $PB_IF_MODELS names its folders, else preset tiny with `note`
/// saying what the tiny prior knows.
struct DefaultPrior {
  std::string preset;
  std::string scorer;  // empty: the preset's
  std::vector<std::map<std::string, std::string>> stage_params;
  std::string note;
};
absl::StatusOr<DefaultPrior> ChooseDefaultPrior(const Args& args);

/// --preset (default: ChooseDefaultPrior's), then --config, then the other flags, each over the
/// last. Mock scorers only when --scorer names them.
absl::Status BuildEditConfig(const Args& args, EditConfig& config);

/// --tls-cert, --tls-key (the server's certificate) and --tls-client-ca (mutual TLS: only
/// clients with a certificate from this CA get in).
void AddServerTlsFlags(Args& args);
/// --host, --port and --metrics-port of a server process.
void AddListenFlags(Args& args);
absl::StatusOr<ListenAddress> ListenFromFlags(const Args& args);
/// The server flags as TlsOptions, every file read and checked; errors name the flag.
absl::StatusOr<TlsOptions> ServerTlsFromFlags(const Args& args);
/// --tls-ca (the CA that verifies the servers this process calls), --tls-client-cert and
/// --tls-client-key (its own certificate, for servers that require mutual TLS).
void AddClientTlsFlags(Args& args);
absl::StatusOr<TlsOptions> ClientTlsFromFlags(const Args& args);
/// The environment variable a client takes its bearer token from without --token-file.
inline constexpr char kTokenEnvironment[] = "PAINTBRUSH_TOKEN";
/// The bearer token a client sends: the first of --token-file, else $PAINTBRUSH_TOKEN, else "".
absl::StatusOr<std::string> ClientToken(const Args& args);

}  // namespace pb::cli
