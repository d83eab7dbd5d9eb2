/** @file grpc_security.h
 *  @brief Security of the gRPC links: TLS and mutual-TLS credentials from PEM files (read and
 *  checked when the credentials are built, errors naming the file), and static bearer tokens
 *  (token files, the `authorization` metadata, the server-side check). */
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "absl/strings/string_view.h"
#include "common/status.h"

namespace grpc {
class Channel;
class ChannelArguments;
class ChannelCredentials;
class ServerContextBase;
class ServerCredentials;
}  // namespace grpc

namespace pb {

/// The PEM files of one end of a link; all empty means plaintext.
struct TlsOptions {
  /// The certificate chain this end presents: a server's own, or a client's for mutual TLS.
  std::string cert_file;
  /// The private key of cert_file (unencrypted PEM).
  std::string key_file;
  /// Trusted CA certificates: a client verifies the server with them, a server its clients.
  std::string ca_file;
  /// Server only: refuse clients without a certificate that chains to ca_file (mutual TLS).
  bool require_client_cert = false;
  /// Client only: the name the server's certificate must carry; empty takes the target's host.
  std::string server_name;

  bool enabled() const { return !cert_file.empty() || !key_file.empty() || !ca_file.empty(); }
};

enum class PemContent { kCertificates, kPrivateKey };

/// Reads a PEM file and checks that it holds well-formed blocks of `content` (certificates, or
/// one unencrypted private key); errors name the file and what is wrong with it.
absl::StatusOr<std::string> ReadPemFile(const std::string& path, PemContent content);

/// Plaintext when `tls` is empty. Otherwise TLS with cert_file and key_file (both required);
/// with ca_file, client certificates are verified against it, and required when
/// require_client_cert is set (which needs ca_file).
absl::StatusOr<std::shared_ptr<grpc::ServerCredentials>> ServerCredentials(const TlsOptions& tls);

/// What a server adds to "cannot listen" when it has TLS options: gRPC checks that the key
/// belongs to the certificate only when the listener starts.
inline constexpr char kTlsListenHint[] = " (or the TLS private key does not match the certificate)";

/// Plaintext when `tls` is empty. Otherwise TLS that verifies the server's certificate (chain
/// and host name) against ca_file (required), presenting cert_file and key_file when given.
absl::StatusOr<std::shared_ptr<grpc::ChannelCredentials>> ChannelCredentials(const TlsOptions& tls);

/// A channel to `target` with ChannelCredentials(tls) and `args`, checking server certificates
/// for tls.server_name when set. Over TLS a list of addresses ("ipv4:a:1,b:2") needs
/// server_name: its replicas cannot carry the list as their name.
absl::StatusOr<std::shared_ptr<grpc::Channel>> MakeChannel(const std::string& target,
                                                           const TlsOptions& tls,
                                                           grpc::ChannelArguments args);

/// The tokens in a token file: one per line, surrounding blanks trimmed, empty lines and lines
/// starting with '#' skipped. Each must be at least 16 characters of [A-Za-z0-9-._~+/] (then
/// '=' padding, RFC 6750); an error names the file and line. A file without tokens is an error.
absl::StatusOr<std::vector<std::string>> ReadTokenFile(const std::string& path);

/// The metadata a client sends its bearer token in.
inline constexpr char kAuthorizationMetadata[] = "authorization";
/// "Bearer <token>".
std::string BearerValue(absl::string_view token);

/// OK when `tokens` is empty (no authentication) or the call's `authorization` metadata is
/// "Bearer T" with T one of `tokens` (compared in constant time). Otherwise UNAUTHENTICATED
/// "missing or invalid bearer token", and a line on stderr naming `method` and the peer (never
/// the token).
absl::Status CheckBearerToken(const grpc::ServerContextBase& context,
                              const std::vector<std::string>& tokens, absl::string_view method);

}  // namespace pb
