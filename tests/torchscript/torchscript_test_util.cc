#include "tests/torchscript/torchscript_test_util.h"

#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <sstream>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_split.h"

namespace pb {
namespace {

namespace fs = std::filesystem;

constexpr char kPython[] = "/usr/bin/python3";
constexpr char kSetupHint[] =
    "run tools/setup (the stand-ins need /usr/bin/python3 with python3-torch and "
    "python3-sentencepiece, and spm_train from the sentencepiece package)";

std::string ReadText(const fs::path& path) {
  std::ifstream file(path, std::ios::binary);
  std::stringstream text;
  text << file.rdbuf();
  return text.str();
}

// FNV-1a: a stable name for one version of the generator.
std::string Fingerprint(const std::string& bytes) {
  uint64_t h = 0xcbf29ce484222325ull;
  for (unsigned char c : bytes) h = (h ^ c) * 0x100000001b3ull;
  return absl::StrFormat("%016x", h);
}

StandinModels Layout(const fs::path& root) {
  return {(root / "stage1").string(), (root / "stage2").string(), (root / "stage1_fp16").string(),
          (root / "reference").string()};
}

absl::StatusOr<StandinModels> Generate() {
  const fs::path script = fs::path(PB_SOURCE_DIR) / "tools" / "make_standin_models.py";
  if (!fs::exists(kPython)) {
    return absl::FailedPreconditionError(absl::StrCat(kPython, " not found; ", kSetupHint));
  }
  const std::string script_text = ReadText(script);
  if (script_text.empty()) return absl::NotFoundError(absl::StrCat(script.string(), " is missing"));
  const fs::path parent = fs::path(PB_BINARY_DIR) / "tests" / "torchscript-standin";
  const fs::path root = parent / Fingerprint(script_text);
  if (fs::exists(root)) return Layout(root);

  // Each process writes its own folder and renames it into place; the first rename wins.
  std::error_code error;
  fs::create_directories(parent, error);
  const std::string tag = absl::StrCat("tmp-", getpid(), "-",
                                       std::chrono::steady_clock::now().time_since_epoch().count());
  const fs::path tmp = parent / tag;
  const fs::path log = parent / (tag + ".log");
  const std::string command = absl::StrCat(kPython, " '", script.string(), "' '", tmp.string(),
                                           "' > '", log.string(), "' 2>&1");
  const int rc = std::system(command.c_str());
  const std::string output = ReadText(log);
  fs::remove(log, error);
  if (rc != 0) {
    fs::remove_all(tmp, error);
    return absl::FailedPreconditionError(absl::StrCat("tools/make_standin_models.py failed (", rc,
                                                      "): ", output, "\nHint: ", kSetupHint));
  }
  fs::rename(tmp, root, error);
  if (error) fs::remove_all(tmp, error);
  if (!fs::exists(root)) {
    return absl::InternalError(absl::StrCat("cannot move the stand-ins to ", root.string()));
  }
  // Generations of older script versions are stale now.
  for (const fs::directory_entry& entry : fs::directory_iterator(parent, error)) {
    const std::string name = entry.path().filename().string();
    if (entry.path() != root && name.rfind("tmp-", 0) != 0) fs::remove_all(entry.path(), error);
  }
  return Layout(root);
}

ImageBatch ReadBatch(const StandinModels& models, const std::string& name, int batch,
                     int resolution) {
  ImageBatch images(batch, 3, resolution, resolution);
  std::vector<float> data = ReadFloats(models, name);
  if (data.size() == images.data.size()) images.data = std::move(data);
  return images;
}

template <typename T>
std::vector<T> ParseList(const std::string& text) {
  std::vector<T> values;
  for (absl::string_view word : absl::StrSplit(text, ' ', absl::SkipEmpty())) {
    T value{};
    if (absl::SimpleAtoi(word, &value)) values.push_back(value);
  }
  return values;
}

}  // namespace

const absl::StatusOr<StandinModels>& Standins() {
  static const auto* models = new absl::StatusOr<StandinModels>(Generate());
  return *models;
}

std::map<std::string, std::string> ReadReferenceValues(const StandinModels& models) {
  std::map<std::string, std::string> values;
  std::istringstream lines(ReadText(fs::path(models.reference) / "requests.txt"));
  for (std::string line; std::getline(lines, line);) {
    const size_t space = line.find(' ');
    if (space != std::string::npos) values[line.substr(0, space)] = line.substr(space + 1);
  }
  return values;
}

std::vector<float> ReadFloats(const StandinModels& models, const std::string& name) {
  const std::string bytes = ReadText(fs::path(models.reference) / name);
  std::vector<float> values(bytes.size() / sizeof(float));
  std::memcpy(values.data(), bytes.data(), values.size() * sizeof(float));  // x86: little-endian
  return values;
}

ScoreRequest ReferenceRequest(const StandinModels& models, int stage) {
  std::map<std::string, std::string> values = ReadReferenceValues(models);
  const std::string prefix = absl::StrCat("stage", stage, ".");
  ScoreRequest request;
  request.stage = stage;
  request.prompt = values["prompt"];
  request.t = ParseList<int>(values[prefix + "t"]);
  request.noise_seeds = ParseList<uint64_t>(values[prefix + "seeds"]);
  const int batch = int(request.t.size());
  if (stage == 1) {
    request.images = ReadBatch(models, "stage1_images.f32", batch, 64);
  } else {
    request.images = ReadBatch(models, "stage2_images.f32", batch, 256);
    request.lower_images = ReadBatch(models, "stage2_lower_images.f32", batch, 64);
    request.s = ParseList<int>(values[prefix + "s"]);
  }
  return request;
}

StageConfig TorchScriptConfig(const std::string& folder, int stage,
                              std::map<std::string, std::string> params) {
  StageConfig config;
  config.type = "torchscript";
  config.stage = stage;
  config.resolution = stage == 1 ? 64 : 256;
  config.lower_resolution = stage == 1 ? 0 : 64;
  config.params = std::move(params);
  config.params["model"] = folder;
  return config;
}

double MaxAbsDiff(const std::vector<float>& a, const std::vector<float>& b) {
  if (a.size() != b.size()) return std::numeric_limits<double>::infinity();
  double diff = 0.0;
  for (size_t i = 0; i < a.size(); ++i) {
    const double d = std::fabs(double(a[i]) - b[i]);
    if (std::isnan(d)) return std::numeric_limits<double>::infinity();
    diff = std::max(diff, d);
  }
  return diff;
}

}  // namespace pb
