#include "common/grpc_security.h"

#include <grpcpp/create_channel.h>
#include <grpcpp/security/credentials.h>
#include <grpcpp/security/server_credentials.h>
#include <grpcpp/server_context.h>

#include <cstdio>
#include <utility>

#include "absl/strings/ascii.h"
#include "absl/strings/escaping.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "absl/strings/strip.h"
#include "common/atomic_file.h"

namespace pb {
namespace {

constexpr size_t kMinTokenLength = 16;
constexpr absl::string_view kBearerScheme = "Bearer ";

struct PemBlock {
  std::string label;  // "CERTIFICATE", "PRIVATE KEY", ...
  int line = 0;       // of its BEGIN line, 1-based
  bool encrypted = false;
  std::string der;
};

absl::Status PemError(const std::string& path, absl::string_view problem) {
  return absl::InvalidArgumentError(absl::StrCat(path, ": ", problem));
}

// The blocks of a PEM text. Text between blocks is allowed (openssl writes "Bag Attributes" and
// the like there); inside a block only RFC 1421 headers and base64 of a DER SEQUENCE.
absl::StatusOr<std::vector<PemBlock>> ParsePem(absl::string_view text, const std::string& path) {
  std::vector<PemBlock> blocks;
  bool inside = false;
  std::string body;
  int number = 0;
  for (absl::string_view line : absl::StrSplit(text, '\n')) {
    ++number;
    line = absl::StripAsciiWhitespace(line);
    if (!inside) {
      if (absl::ConsumePrefix(&line, "-----BEGIN ") && absl::ConsumeSuffix(&line, "-----")) {
        PemBlock& block = blocks.emplace_back();
        block.label = std::string(line);
        block.line = number;
        inside = true;
        body.clear();
      }
      continue;
    }
    PemBlock& block = blocks.back();
    if (absl::ConsumePrefix(&line, "-----END ")) {
      if (!absl::ConsumeSuffix(&line, "-----") || line != block.label) {
        return PemError(path, absl::StrCat("line ", number, ": \"-----END ", line,
                                           "\" does not close the BEGIN ", block.label, " of line ",
                                           block.line));
      }
      if (!absl::Base64Unescape(body, &block.der) || block.der.empty() || block.der[0] != 0x30) {
        return PemError(path, absl::StrCat("the ", block.label, " block of line ", block.line,
                                           " is not base64 of DER data"));
      }
      inside = false;
    } else if (line.find(':') != absl::string_view::npos) {
      if (absl::StartsWith(line, "Proc-Type:") && absl::StrContains(line, "ENCRYPTED")) {
        block.encrypted = true;
      }
    } else {
      absl::StrAppend(&body, line);
    }
  }
  if (inside) {
    return PemError(path, absl::StrCat("the BEGIN ", blocks.back().label, " of line ",
                                       blocks.back().line, " has no END line"));
  }
  if (blocks.empty()) return PemError(path, "not a PEM file (no \"-----BEGIN ...-----\" line)");
  return blocks;
}

bool IsPrivateKeyLabel(absl::string_view label) {
  return label == "PRIVATE KEY" || label == "RSA PRIVATE KEY" || label == "EC PRIVATE KEY";
}

std::string Labels(const std::vector<PemBlock>& blocks) {
  std::string labels;
  for (const PemBlock& block : blocks)
    absl::StrAppend(&labels, labels.empty() ? "" : ", ", block.label);
  return labels;
}

// RFC 6750's b64token: what may follow "Bearer " in a header.
bool IsTokenText(absl::string_view token) {
  size_t end = token.size();
  while (end > 0 && token[end - 1] == '=') --end;
  if (end == 0) return false;
  for (size_t i = 0; i < end; ++i) {
    const char c = token[i];
    if (!absl::ascii_isalnum(c) && c != '-' && c != '.' && c != '_' && c != '~' && c != '+' &&
        c != '/') {
      return false;
    }
  }
  return true;
}

// Takes time that depends on the lengths only, not on where the texts differ.
bool ConstantTimeEquals(absl::string_view presented, absl::string_view expected) {
  unsigned diff = presented.size() != expected.size() ? 1 : 0;
  for (size_t i = 0; i < expected.size(); ++i) {
    const unsigned char p = i < presented.size() ? presented[i] : 0;
    diff |= p ^ static_cast<unsigned char>(expected[i]);
  }
  return diff == 0;
}

// "Bearer T" (scheme case-insensitive, RFC 7235) with T one of `tokens`; every token is
// compared, so the time does not tell which one came close.
bool BearerMatches(absl::string_view value, const std::vector<std::string>& tokens) {
  if (value.size() < kBearerScheme.size() ||
      !absl::EqualsIgnoreCase(value.substr(0, kBearerScheme.size()), kBearerScheme)) {
    return false;
  }
  const absl::string_view token = absl::StripAsciiWhitespace(value.substr(kBearerScheme.size()));
  bool matched = false;
  for (const std::string& expected : tokens) matched |= ConstantTimeEquals(token, expected);
  return matched;
}

}  // namespace

absl::StatusOr<std::string> ReadPemFile(const std::string& path, PemContent content) {
  ASSIGN_OR_RETURN(std::string text, ReadFile(path));
  ASSIGN_OR_RETURN(const std::vector<PemBlock> blocks, ParsePem(text, path));
  if (content == PemContent::kCertificates) {
    for (const PemBlock& block : blocks) {
      if (block.label == "CERTIFICATE") return text;
    }
    return PemError(path, absl::StrCat("holds no CERTIFICATE block (found ", Labels(blocks), ")"));
  }
  int keys = 0;
  for (const PemBlock& block : blocks) {
    if (block.label == "ENCRYPTED PRIVATE KEY" ||
        (IsPrivateKeyLabel(block.label) && block.encrypted)) {
      return PemError(path, absl::StrCat("the private key of line ", block.line,
                                         " is encrypted; gRPC needs it unencrypted (openssl pkey "
                                         "-in KEY -out PLAIN)"));
    }
    keys += IsPrivateKeyLabel(block.label) ? 1 : 0;
  }
  if (keys != 1) {
    return PemError(path, absl::StrCat("expected one PRIVATE KEY block, found ",
                                       keys == 0 ? Labels(blocks) : absl::StrCat(keys, " keys")));
  }
  return text;
}

absl::StatusOr<std::shared_ptr<grpc::ServerCredentials>> ServerCredentials(const TlsOptions& tls) {
  if (!tls.enabled()) return grpc::InsecureServerCredentials();
  if (tls.cert_file.empty() || tls.key_file.empty()) {
    return absl::InvalidArgumentError(
        "TLS: a server needs its certificate (cert_file) and its private key (key_file)");
  }
  if (tls.require_client_cert && tls.ca_file.empty()) {
    return absl::InvalidArgumentError(
        "TLS: require_client_cert needs the CA that signs client certificates (ca_file)");
  }
  grpc::SslServerCredentialsOptions options(
      tls.ca_file.empty()       ? GRPC_SSL_DONT_REQUEST_CLIENT_CERTIFICATE
      : tls.require_client_cert ? GRPC_SSL_REQUEST_AND_REQUIRE_CLIENT_CERTIFICATE_AND_VERIFY
                                : GRPC_SSL_REQUEST_CLIENT_CERTIFICATE_AND_VERIFY);
  grpc::SslServerCredentialsOptions::PemKeyCertPair pair;
  ASSIGN_OR_RETURN(pair.cert_chain, ReadPemFile(tls.cert_file, PemContent::kCertificates));
  ASSIGN_OR_RETURN(pair.private_key, ReadPemFile(tls.key_file, PemContent::kPrivateKey));
  options.pem_key_cert_pairs.push_back(std::move(pair));
  if (!tls.ca_file.empty()) {
    ASSIGN_OR_RETURN(options.pem_root_certs, ReadPemFile(tls.ca_file, PemContent::kCertificates));
  }
  std::shared_ptr<grpc::ServerCredentials> credentials = grpc::SslServerCredentials(options);
  if (credentials == nullptr) return absl::InternalError("TLS: gRPC made no server credentials");
  return credentials;
}

absl::StatusOr<std::shared_ptr<grpc::ChannelCredentials>> ChannelCredentials(
    const TlsOptions& tls) {
  if (!tls.enabled()) return grpc::InsecureChannelCredentials();
  if (tls.ca_file.empty()) {
    return absl::InvalidArgumentError(
        "TLS: a client needs the CA certificates that verify the server (ca_file)");
  }
  if (tls.cert_file.empty() != tls.key_file.empty()) {
    return absl::InvalidArgumentError(
        "TLS: a client certificate (cert_file) and its private key (key_file) go together");
  }
  grpc::SslCredentialsOptions options;
  ASSIGN_OR_RETURN(options.pem_root_certs, ReadPemFile(tls.ca_file, PemContent::kCertificates));
  if (!tls.cert_file.empty()) {
    ASSIGN_OR_RETURN(options.pem_cert_chain, ReadPemFile(tls.cert_file, PemContent::kCertificates));
    ASSIGN_OR_RETURN(options.pem_private_key, ReadPemFile(tls.key_file, PemContent::kPrivateKey));
  }
  std::shared_ptr<grpc::ChannelCredentials> credentials = grpc::SslCredentials(options);
  if (credentials == nullptr) return absl::InternalError("TLS: gRPC made no channel credentials");
  return credentials;
}

absl::StatusOr<std::shared_ptr<grpc::Channel>> MakeChannel(const std::string& target,
                                                           const TlsOptions& tls,
                                                           grpc::ChannelArguments args) {
  ASSIGN_OR_RETURN(const std::shared_ptr<grpc::ChannelCredentials> credentials,
                   ChannelCredentials(tls));
  if (tls.enabled()) {
    const bool list = (absl::StartsWith(target, "ipv4:") || absl::StartsWith(target, "ipv6:")) &&
                      absl::StrContains(target, ',');
    if (list && tls.server_name.empty()) {
      return absl::InvalidArgumentError(
          absl::StrCat("TLS to the address list ", target,
                       " needs the name its servers' certificates carry "
                       "(server_name; or use a dns:/// name)"));
    }
    if (!tls.server_name.empty()) args.SetSslTargetNameOverride(tls.server_name);
  }
  return grpc::CreateCustomChannel(target, credentials, args);
}

absl::StatusOr<std::vector<std::string>> ReadTokenFile(const std::string& path) {
  ASSIGN_OR_RETURN(const std::string text, ReadFile(path));
  std::vector<std::string> tokens;
  int number = 0;
  for (absl::string_view line : absl::StrSplit(text, '\n')) {
    ++number;
    line = absl::StripAsciiWhitespace(line);
    if (line.empty() || line[0] == '#') continue;
    // Never echo the line: it may be a real token with a typo.
    if (!IsTokenText(line)) {
      return absl::InvalidArgumentError(
          absl::StrCat(path, ":", number,
                       ": not a token (one token per line, of A-Z a-z 0-9 - . _ ~ + / "
                       "then '=' padding; e.g. `openssl rand -hex 32`)"));
    }
    if (line.size() < kMinTokenLength) {
      return absl::InvalidArgumentError(absl::StrCat(path, ":", number, ": token of ", line.size(),
                                                     " characters; use at least ",
                                                     kMinTokenLength));
    }
    tokens.emplace_back(line);
  }
  if (tokens.empty()) {
    return absl::InvalidArgumentError(absl::StrCat(path, ": holds no token"));
  }
  return tokens;
}

std::string BearerValue(absl::string_view token) { return absl::StrCat(kBearerScheme, token); }

absl::Status CheckBearerToken(const grpc::ServerContextBase& context,
                              const std::vector<std::string>& tokens, absl::string_view method) {
  if (tokens.empty()) return absl::OkStatus();
  const auto& metadata = context.client_metadata();
  const auto found = metadata.find(kAuthorizationMetadata);
  if (found != metadata.end() &&
      BearerMatches(absl::string_view(found->second.data(), found->second.size()), tokens)) {
    return absl::OkStatus();
  }
  std::fprintf(stderr, "refused %s from %s: %s bearer token\n", std::string(method).c_str(),
               context.peer().c_str(), found == metadata.end() ? "no" : "invalid");
  return absl::UnauthenticatedError("missing or invalid bearer token");
}

}  // namespace pb
