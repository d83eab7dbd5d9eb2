#include "tests/security/certificates_util.h"

#include <gtest/gtest.h>

#include <fstream>

#include "absl/strings/str_cat.h"
#include "tests/support/run_command.h"
#include "tests/support/scratch_dir.h"

namespace pb::test {
namespace {

constexpr char kNewKey[] = "-newkey ec -pkeyopt ec_paramgen_curve:prime256v1 -nodes";

bool Run(const std::string& command) {
  int status = 0;
  const std::string output = test_support::RunCommand(command, &status);
  if (status != 0) ADD_FAILURE() << command << " exited " << status << ":\n" << output;
  return status == 0;
}

// A self-signed CA certificate and its key, as dir/name.pem and dir/name.key.
bool MakeCa(const std::string& dir, const std::string& name, const std::string& common_name) {
  return Run(absl::StrCat("openssl req -x509 ", kNewKey, " -days 2 -subj '/CN=", common_name,
                          "' -addext basicConstraints=critical,CA:TRUE",
                          " -addext keyUsage=critical,keyCertSign,cRLSign -keyout ", dir, "/", name,
                          ".key -out ", dir, "/", name, ".pem"));
}

// A leaf certificate signed by dir/ca.{pem,key} with the extensions in `extensions`.
bool MakeLeaf(const std::string& dir, const std::string& ca, const std::string& name,
              const std::string& common_name, const std::string& extensions, int serial) {
  const std::string ext_file = absl::StrCat(dir, "/", name, ".ext");
  const std::string csr = absl::StrCat(dir, "/", name, ".csr");
  std::ofstream(ext_file) << extensions << "\n";
  return Run(absl::StrCat("openssl req ", kNewKey, " -subj '/CN=", common_name, "' -keyout ", dir,
                          "/", name, ".key -out ", csr)) &&
         Run(absl::StrCat("openssl x509 -req -in ", csr, " -CA ", dir, "/", ca, ".pem -CAkey ", dir,
                          "/", ca, ".key -set_serial ", serial, " -days 2 -extfile ", ext_file,
                          " -out ", dir, "/", name, ".pem"));
}

TestCertificates Make(const std::string& dir) {
  const std::string server_ext =
      "basicConstraints=CA:FALSE\nextendedKeyUsage=serverAuth\n"
      "subjectAltName=IP:127.0.0.1,DNS:localhost";
  const std::string client_ext = "basicConstraints=CA:FALSE\nextendedKeyUsage=clientAuth";
  const bool made =
      MakeCa(dir, "ca", "Paintbrush test CA") &&
      MakeLeaf(dir, "ca", "server", "localhost", server_ext, 1) &&
      MakeLeaf(dir, "ca", "client", "paintbrush-coordinator", client_ext, 2) &&
      MakeCa(dir, "other-ca", "Unrelated CA") &&
      MakeLeaf(dir, "other-ca", "other-client", "paintbrush-coordinator", client_ext, 3);
  if (!made) return {};
  const auto at = [&dir](const char* name) { return absl::StrCat(dir, "/", name); };
  TestCertificates c;
  c.dir = dir;
  c.ca = at("ca.pem");
  c.ca_key = at("ca.key");
  c.server_cert = at("server.pem");
  c.server_key = at("server.key");
  c.client_cert = at("client.pem");
  c.client_key = at("client.key");
  c.other_ca = at("other-ca.pem");
  c.other_ca_key = at("other-ca.key");
  c.other_client_cert = at("other-client.pem");
  c.other_client_key = at("other-client.key");
  return c;
}

}  // namespace

TlsOptions TestCertificates::Server(bool mutual) const {
  TlsOptions tls;
  tls.cert_file = server_cert;
  tls.key_file = server_key;
  if (mutual) {
    tls.ca_file = ca;
    tls.require_client_cert = true;
  }
  return tls;
}

TlsOptions TestCertificates::Client(bool with_cert) const {
  TlsOptions tls;
  tls.ca_file = ca;
  if (with_cert) {
    tls.cert_file = client_cert;
    tls.key_file = client_key;
  }
  return tls;
}

const TestCertificates& Certificates() {
  // Destroyed, folder and all, when the test process exits.
  static const test_support::ScratchDir dir;
  static const TestCertificates certificates = Make(dir.path());
  return certificates;
}

}  // namespace pb::test
