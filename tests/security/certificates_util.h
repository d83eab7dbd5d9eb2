// Test certificates made with the `openssl` CLI, and the TlsOptions of each end built from
// them: a CA, a server certificate for 127.0.0.1 and localhost, a client certificate, and a
// second, unrelated CA with a client certificate of its own.
#pragma once

#include <string>

#include "common/grpc_security.h"

namespace pb::test {

struct TestCertificates {
  std::string dir;
  std::string ca, ca_key;                           // the CA every good end trusts
  std::string server_cert, server_key;              // SAN IP:127.0.0.1, DNS:localhost; from `ca`
  std::string client_cert, client_key;              // clientAuth; from `ca`
  std::string other_ca, other_ca_key;               // unrelated to `ca`
  std::string other_client_cert, other_client_key;  // clientAuth; from `other_ca`

  /// The server's certificate; with `mutual`, clients need a certificate from `ca`.
  TlsOptions Server(bool mutual) const;
  /// Trusts `ca`; with `with_cert`, presents the client certificate.
  TlsOptions Client(bool with_cert) const;
};

/// Made once per test process in a scratch folder (a test failure, and empty paths, when the
/// openssl CLI fails).
const TestCertificates& Certificates();

}  // namespace pb::test
