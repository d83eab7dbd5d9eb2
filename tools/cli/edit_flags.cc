#include "tools/cli/edit_flags.h"

#include <cstdio>
#include <cstdlib>
#include <filesystem>

#include "absl/strings/ascii.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "prior/prior_dataset.h"

namespace pb::cli {
namespace {

absl::Status ParseRamp(const std::string& flag, const std::string& text, LambdaRamp& out) {
  const std::vector<std::string> parts = absl::StrSplit(text, ',');
  double a = 0, b = 0;
  if (parts.empty() || parts.size() > 2 || !absl::SimpleAtod(parts[0], &a) ||
      (parts.size() == 2 && !absl::SimpleAtod(parts[1], &b)))
    return absl::InvalidArgumentError(
        absl::StrCat("--", flag, ": expected a number or START,END, got \"", text, "\""));
  out = {a, parts.size() == 2 ? b : a};
  for (double v : {out.start, out.end})
    if (!(v >= 0 && v <= 1e4))
      return absl::InvalidArgumentError(absl::StrCat("--", flag, ": each weight must be in [0, 10000], got ", v));
  return absl::OkStatus();
}

// A flag that sets a bounded config value is checked against the same range, under its own name.
absl::StatusOr<int> IntFlag(const Args& args, const std::string& flag, Range range) {
  return args.GetInt(flag, int(range.lo), int(range.hi));
}

// Reads the file a flag names, when given, so that a bad one fails at start naming the flag.
absl::Status CheckPemFlag(const Args& args, const std::string& flag, PemContent content) {
  if (!args.Has(flag)) return absl::OkStatus();
  const absl::StatusOr<std::string> pem = ReadPemFile(args.Get(flag), content);
  if (pem.ok()) return absl::OkStatus();
  return absl::Status(pem.status().code(), absl::StrCat("--", flag, ": ", pem.status().message()));
}

absl::Status CheckPair(const Args& args, const char* cert, const char* key) {
  if (args.Has(cert) == args.Has(key)) return absl::OkStatus();
  return absl::InvalidArgumentError(absl::StrCat("--", cert, " and --", key, " go together"));
}

// Flags override the config file, which overrides the preset.
absl::Status ApplyFlags(const Args& args, EditConfig& c) {
  if (args.Has("mesh")) c.mesh = args.Get("mesh");
  if (args.Has("object")) c.prompt.object = args.Get("object");
  if (args.Has("edit")) c.prompt.edit = args.Get("edit");
  if (args.Has("style")) c.prompt.style = args.Get("style");
  if (args.Has("prefix")) c.prompt.prefix = args.Get("prefix");
  if (args.Has("steps")) {
    ASSIGN_OR_RETURN(c.steps, IntFlag(args, "steps", config_range::kSteps));
  }
  if (args.Has("seed")) {
    uint64_t seed = 0;
    if (!absl::SimpleAtoi(args.Get("seed"), &seed))
      return absl::InvalidArgumentError(
          absl::StrCat("--seed: expected a non-negative integer, got \"", args.Get("seed"), "\""));
    c.seed = seed;
  }
  if (args.Has("views")) {
    ASSIGN_OR_RETURN(c.views, IntFlag(args, "views", config_range::kViews));
  }
  if (args.Has("texture-res")) {
    ASSIGN_OR_RETURN(c.model.texture_resolution, IntFlag(args, "texture-res", config_range::kTextureResolution));
    c.export_resolution = c.model.texture_resolution;
  }
  if (args.Has("export-res")) {
    ASSIGN_OR_RETURN(c.export_resolution, IntFlag(args, "export-res", config_range::kExportResolution));
  }
  if (args.Has("checkpoint-every")) {
    ASSIGN_OR_RETURN(c.checkpoint_every, IntFlag(args, "checkpoint-every", config_range::kCheckpointEvery));
  }
  if (args.Has("threads")) {
    ASSIGN_OR_RETURN(c.model.threads, IntFlag(args, "threads", config_range::kThreads));
  }
  if (args.Has("scorer")) c.scorer = args.Get("scorer");
  ASSIGN_OR_RETURN(const auto stage_flags, args.GetNumbered("stage"));
  for (const auto& [i, addresses] : stage_flags) {
    if (int(c.stage_addresses.size()) < i) c.stage_addresses.resize(i);
    c.stage_addresses[i - 1] = addresses;
  }
  if (args.Has("sampling")) {
    const std::string s = args.Get("sampling");
    if (s != "surface" && s != "texel")
      return absl::InvalidArgumentError("--sampling: expected surface or texel");
    c.model.sampling = s == "surface" ? SamplingMode::kSurface : SamplingMode::kTexel;
  }
  if (args.Has("stages")) {
    const std::string s = args.Get("stages");
    if (s == "csd")
      c.stages = StageSelection::kCascade;
    else if (s == "stage1" || s == "sds")
      c.stages = StageSelection::kStage1Only;
    else if (s == "stage2")
      c.stages = StageSelection::kStage2Only;
    else
      return absl::InvalidArgumentError(
          absl::StrCat("--stages: expected csd, stage1 (sds) or stage2, got \"", s, "\""));
  }
  for (int i = 1; i <= 2; ++i) {
    const std::string flag = absl::StrCat("lambda", i);
    if (!args.Has(flag)) continue;
    if (int(c.lambdas.size()) < i)
      return absl::InvalidArgumentError(absl::StrCat("--", flag, ": no stage ", i));
    RETURN_IF_ERROR(ParseRamp(flag, args.Get(flag), c.lambdas[i - 1]));
  }
  if (args.Has("composition")) {
    const std::string s = args.Get("composition");
    if (s == "simultaneous")
      c.composition = Composition::kSimultaneous;
    else if (s == "in_series" || s == "in-series")
      c.composition = Composition::kInSeries;
    else if (s == "independent")
      c.composition = Composition::kIndependent;
    else
      return absl::InvalidArgumentError(
          absl::StrCat("--composition: expected simultaneous, in_series or independent"));
  }
  if (args.Has("guidance")) {
    ASSIGN_OR_RETURN(c.guidance_scale, args.GetDouble("guidance"));
    if (!(c.guidance_scale >= 0 && c.guidance_scale <= 1e4))
      return absl::InvalidArgumentError(absl::StrCat("--guidance: must be in [0, 10000], got ", c.guidance_scale));
  }
  if (args.Has("stage-param")) {
    // The same backend settings for every stage, e.g. weights=DIR for scorer tiny.
    std::map<std::string, std::string> params;
    for (absl::string_view item : absl::StrSplit(args.Get("stage-param"), ',', absl::SkipWhitespace())) {
      const std::vector<std::string> kv = absl::StrSplit(item, absl::MaxSplits('=', 1));
      if (kv.size() != 2 || kv[0].empty())
        return absl::InvalidArgumentError(
            absl::StrCat("--stage-param: expected KEY=VALUE[,KEY=VALUE...], got \"", item, "\""));
      params[kv[0]] = kv[1];
    }
    c.stage_params.assign(c.stage_resolutions.size(), params);
  }
  if (args.On("no-background")) c.model.background_branch = false;
  if (args.On("background-from-texture")) c.model.background_from_texture = true;
  return absl::OkStatus();
}

}  // namespace

void AddEditFlags(Args& args, bool local) {
  args.Value("mesh", "PATH", "OBJ, glTF/GLB file or builtin:NAME[?seed=N]", "builtin:creature")
      .Value("object", "WORD", "what the mesh is (prompt)", "creature")
      .Value("edit", "WORDS", "the region to paint (prompt)", "tail")
      .Value("style", "WORDS", "how to paint it (prompt)", "blue")
      .Value("prefix", "WORD", "article before the style, e.g. \"a\"")
      .Value("config", "FILE", "JSON or YAML config (see --print-config for every key)")
      .Value("preset", "NAME",
             "paper (the authors' settings), paper-hashgrid (the same with hash-grid fields), fast "
             "(CPU-friendly), tiny (fast fields, scored by the tiny prior) or tiny-hashgrid; default: "
             "paper-hashgrid on DeepFloyd IF when --if-models or $PB_IF_MODELS names its weights, else tiny")
      .Value("if-models", "DIR",
             "DeepFloyd IF as TorchScript folders DIR/stage1 and DIR/stage2 (docs/torchscript-backend.md); "
             "default: $PB_IF_MODELS")
      .Value("steps", "N", "optimization steps")
      .Value("seed", "N", "random seed (same seed, same outputs)")
      .Value("views", "N", "views per step")
      .Value("texture-res", "PX", "texel-mode map size and export size")
      .Value("export-res", "PX", "export texture size (super-resolution queries the fields)")
      .Value("sampling", "MODE",
             "surface (fields at visible pixels) or texel (bake maps, the paper's way)");
  if (local)
    args.Value("scorer", "TYPE",
               "scorer backend for every stage: tiny, mock, region, gaussian, zero, torchscript, or grpc")
        .Value("stage-param", "K=V[,K=V]", "backend settings for every stage (e.g. weights=DIR for tiny)")
        .Numbered("stage", int(config_range::kCascadeStages.hi), "ADDRS",
                  "with --scorer grpc: stage-N scorers, host:port[,host:port...] or dns:///name:port");
  args.Value("stages", "SEL", "csd (all stages), stage1 (plain SDS) or stage2 (stage 2 only)")
      .Value("lambda1", "W[,END]", "stage-1 weight, or a linear ramp over the run")
      .Value("lambda2", "W[,END]", "stage-2 weight, or a linear ramp over the run")
      .Value("composition", "MODE", "simultaneous, in_series or independent localization/texture")
      .Value("guidance", "G", "classifier-free guidance scale of learned backends (tiny, torchscript)")
      .Switch("no-background", "drop the background branch")
      .Switch("background-from-texture", "learn the background through the texture field")
      .Value("checkpoint-every", "N", "steps between checkpoints (0 = only at the end)")
      .Value("threads", "N", "CPU threads (0 = all)");
}

const std::vector<std::string>& EditFlagNames() {
  static const auto* names = new std::vector<std::string>{
      "mesh",
      "object",
      "edit",
      "style",
      "prefix",
      "config",
      "preset",
      "if-models",
      "steps",
      "seed",
      "views",
      "texture-res",
      "export-res",
      "sampling",
      "scorer",
      "stages",
      "lambda1",
      "lambda2",
      "composition",
      "no-background",
      "background-from-texture",
      "checkpoint-every",
      "threads",
      "guidance",
      "stage-param",
  };
  return *names;
}

absl::StatusOr<DefaultPrior> ChooseDefaultPrior(const Args& args) {
  DefaultPrior choice;
  std::string dir = args.Get("if-models");
  std::string source = "--if-models";
  if (dir.empty()) {
    const char* env = std::getenv(kIfModelsEnvironment);
    dir = env != nullptr ? env : "";
    source = absl::StrCat("$", kIfModelsEnvironment);
  }
  if (dir.empty()) {
    choice.preset = "tiny";
    choice.note = absl::StrCat(
        "NOTE: no DeepFloyd IF weights (--if-models DIR or $", kIfModelsEnvironment,
        "), so preset tiny: the project's tiny prior, which knows gray creatures (builtin:creature), their parts (",
        absl::StrJoin(SemanticPartNames(), " "), ") in ", absl::StrJoin(StyleColourNames(), " "), ", plain or ",
        absl::StrJoin(std::vector<std::string>(PatternWords().begin() + 1, PatternWords().end()), " "),
        "; name --preset and --scorer for anything else");
    return choice;
  }
  for (const char* stage : {"stage1", "stage2"})
    if (!std::filesystem::is_directory(std::filesystem::path(dir) / stage))
      return absl::InvalidArgumentError(
          absl::StrCat(source, ": ", dir, " has no ", stage, "/ folder (DeepFloyd IF as TorchScript, one folder a stage)"));
  choice.preset = kIfPreset;
  choice.scorer = "torchscript";
  choice.stage_params = {{{"model", (std::filesystem::path(dir) / "stage1").string()}},
                         {{"model", (std::filesystem::path(dir) / "stage2").string()}}};
  return choice;
}

absl::Status BuildEditConfig(const Args& args, EditConfig& config) {
  // Neither preset nor scorer named: the paper's settings on DeepFloyd IF when its weights are
  // configured, else the tiny prior. A named scorer alone keeps the paper's settings; mocks run
  // only when named.
  std::string preset = args.Get("preset");
  DefaultPrior prior;
  if (!args.Has("scorer") && (preset.empty() || args.Has("if-models"))) {
    ASSIGN_OR_RETURN(prior, ChooseDefaultPrior(args));
    if (!preset.empty() && prior.scorer.empty()) prior = DefaultPrior{};  // --preset X, no IF: X as it is
    if (preset.empty()) preset = prior.preset;
  }
  if (preset.empty()) preset = "paper";
  if (absl::Status st = ApplyPreset(preset, config); !st.ok())
    return absl::Status(st.code(), absl::StrCat("--preset: ", st.message()));
  if (!prior.scorer.empty()) {
    config.scorer = prior.scorer;
    config.stage_params = prior.stage_params;
  }
  if (args.Has("config")) RETURN_IF_ERROR(LoadEditConfigFile(args.Get("config"), config));
  RETURN_IF_ERROR(ApplyFlags(args, config));
  if (!prior.note.empty() && config.scorer == "tiny") std::fprintf(stderr, "%s\n", prior.note.c_str());
  return absl::OkStatus();
}

void AddListenFlags(Args& args) {
  args.Value("host", "ADDR", "address to listen on", "0.0.0.0")
      .Value("port", "P", "gRPC port; 0 picks a free one", "0")
      .Value("metrics-port", "Q", "/metrics port; 0 picks a free one, -1 serves none", "0");
}

absl::StatusOr<ListenAddress> ListenFromFlags(const Args& args) {
  ListenAddress listen;
  listen.host = args.Get("host");
  ASSIGN_OR_RETURN(listen.port, args.GetInt("port", 0, 65535));
  ASSIGN_OR_RETURN(listen.metrics_port, args.GetInt("metrics-port", -1, 65535));
  return listen;
}

void AddServerTlsFlags(Args& args) {
  args.Value("tls-cert", "FILE", "serve TLS with this PEM certificate chain (with --tls-key)")
      .Value("tls-key", "FILE", "the PEM private key of --tls-cert")
      .Value("tls-client-ca", "FILE",
             "mutual TLS: admit only clients with a certificate from this CA");
}

absl::StatusOr<TlsOptions> ServerTlsFromFlags(const Args& args) {
  RETURN_IF_ERROR(CheckPair(args, "tls-cert", "tls-key"));
  if (args.Has("tls-client-ca") && !args.Has("tls-cert"))
    return absl::InvalidArgumentError("--tls-client-ca needs --tls-cert and --tls-key");
  RETURN_IF_ERROR(CheckPemFlag(args, "tls-cert", PemContent::kCertificates));
  RETURN_IF_ERROR(CheckPemFlag(args, "tls-key", PemContent::kPrivateKey));
  RETURN_IF_ERROR(CheckPemFlag(args, "tls-client-ca", PemContent::kCertificates));
  TlsOptions tls;
  tls.cert_file = args.Get("tls-cert");
  tls.key_file = args.Get("tls-key");
  tls.ca_file = args.Get("tls-client-ca");
  tls.require_client_cert = args.Has("tls-client-ca");
  return tls;
}

void AddClientTlsFlags(Args& args) {
  args.Value("tls-ca", "FILE", "call servers over TLS, verifying them with this PEM CA certificate")
      .Value("tls-client-cert", "FILE",
             "mutual TLS: present this PEM certificate (with --tls-client-key)")
      .Value("tls-client-key", "FILE", "the PEM private key of --tls-client-cert")
      .Value("tls-server-name", "NAME",
             "the name server certificates must carry (default: the address's host)");
}

absl::StatusOr<TlsOptions> ClientTlsFromFlags(const Args& args) {
  RETURN_IF_ERROR(CheckPair(args, "tls-client-cert", "tls-client-key"));
  for (const char* flag : {"tls-client-cert", "tls-server-name"})
    if (args.Has(flag) && !args.Has("tls-ca"))
      return absl::InvalidArgumentError(
          absl::StrCat("--", flag, " needs --tls-ca (the CA of the servers)"));
  RETURN_IF_ERROR(CheckPemFlag(args, "tls-ca", PemContent::kCertificates));
  RETURN_IF_ERROR(CheckPemFlag(args, "tls-client-cert", PemContent::kCertificates));
  RETURN_IF_ERROR(CheckPemFlag(args, "tls-client-key", PemContent::kPrivateKey));
  TlsOptions tls;
  tls.ca_file = args.Get("tls-ca");
  tls.cert_file = args.Get("tls-client-cert");
  tls.key_file = args.Get("tls-client-key");
  tls.server_name = args.Get("tls-server-name");
  return tls;
}

absl::StatusOr<std::string> ClientToken(const Args& args) {
  if (args.Has("token-file")) {
    absl::StatusOr<std::vector<std::string>> tokens = ReadTokenFile(args.Get("token-file"));
    if (!tokens.ok())
      return absl::Status(tokens.status().code(),
                          absl::StrCat("--token-file: ", tokens.status().message()));
    return tokens->front();
  }
  const char* value = std::getenv(kTokenEnvironment);
  return value == nullptr ? "" : std::string(absl::StripAsciiWhitespace(value));
}

}  // namespace pb::cli
