// prior.json and the default folder of the tiny prior.
#include "scorer/tiny_prior.h"

#include <cstdlib>
#include <filesystem>

#include "absl/strings/str_cat.h"
#include "common/atomic_file.h"
#include "common/structured_text.h"
#include "nlohmann/json.hpp"

namespace pb {
namespace {

using Json = nlohmann::json;
namespace fs = std::filesystem;
constexpr char kConfigFile[] = "prior.json";

Json StageToJson(const TinyStageConfig& s) {
  return {{"stage", s.stage},
          {"resolution", s.resolution},
          {"lower_resolution", s.lower_resolution},
          {"channels", s.channels},
          {"space_to_depth", s.space_to_depth},
          {"prediction", s.prediction},
          {"attention_resolution", s.attention_resolution},
          {"blocks", s.blocks}};
}

}  // namespace

TinyPriorConfig DefaultTinyPriorConfig(std::vector<std::string> vocabulary, const std::string& architecture) {
  TinyPriorConfig c;
  c.vocabulary = {"<pad>", "<unk>"};
  for (std::string& w : vocabulary)
    if (w != "<pad>" && w != "<unk>") c.vocabulary.push_back(std::move(w));
  if (architecture == "v2" || architecture == "v3" || architecture == "v4" || architecture == "v5") {
    c.text_encoder = "tokens";
    c.stages = {{1, 16, 0, {32, 64, 96}, 1, "v", 8}, {2, 64, 16, {32, 64, 96}, 2, "v", architecture == "v3" ? 16 : 8}};
    if (architecture == "v4") c.stages[1].blocks = 2;
    // Full resolution: its levels are 64, 32 and 16, so it attends at 16 (it has no 8).
    if (architecture == "v5") c.stages[1].space_to_depth = 1, c.stages[1].attention_resolution = 16;
  } else {
    c.stages = {{1, 16, 0, {32, 64, 64}, 1, "epsilon"}, {2, 64, 16, {32, 64, 96}, 2, "v"}};
  }
  return c;
}

absl::Status WriteTinyPriorConfig(const TinyPriorConfig& c, const std::string& folder) {
  Json stages = Json::array();
  for (const TinyStageConfig& s : c.stages) stages.push_back(StageToJson(s));
  const Json j = {{"format", "paintbrush-tiny-prior/1"},
                  {"vocabulary", c.vocabulary},
                  {"max_tokens", c.max_tokens},
                  {"text_width", c.text_width},
                  {"cond_dim", c.cond_dim},
                  {"text_encoder", c.text_encoder},
                  {"stages", stages},
                  {"schedule", c.schedule},
                  {"num_timesteps", c.num_timesteps},
                  {"guidance_scale", c.guidance_scale},
                  {"augment_max", c.augment_max},
                  {"z_s_order", c.z_s_order},
                  {"provenance",
                   {{"command", c.command},
                    {"seed", c.seed},
                    {"trained_steps", c.trained_steps},
                    {"dataset_size", c.dataset_size},
                    {"held_out_captions", c.held_out_captions}}}};
  return WriteFileAtomic((fs::path(folder) / kConfigFile).string(), j.dump(2) + "\n");
}

absl::StatusOr<TinyPriorConfig> ReadTinyPriorConfig(const std::string& folder) {
  const std::string path = (fs::path(folder) / kConfigFile).string();
  ASSIGN_OR_RETURN(const std::string text, ReadFile(path));
  ASSIGN_OR_RETURN(const auto parsed, ParseJsonTextSorted(text, path));
  TinyPriorConfig c;
  try {
    const Json& j = parsed;
    if (j.value("format", "") != "paintbrush-tiny-prior/1")
      return absl::InvalidArgumentError(absl::StrCat(path, ": format is not paintbrush-tiny-prior/1"));
    c.vocabulary = j.at("vocabulary").get<std::vector<std::string>>();
    c.max_tokens = j.at("max_tokens").get<int>();
    c.text_width = j.at("text_width").get<int>();
    c.cond_dim = j.at("cond_dim").get<int>();
    c.text_encoder = j.value("text_encoder", "mean");
    if (c.text_encoder != "mean" && c.text_encoder != "tokens")
      return absl::InvalidArgumentError(absl::StrCat(path, ": text_encoder must be mean or tokens"));
    c.schedule = j.at("schedule").get<std::string>();
    c.num_timesteps = j.at("num_timesteps").get<int>();
    c.guidance_scale = j.at("guidance_scale").get<double>();
    c.augment_max = j.value("augment_max", c.num_timesteps);
    c.z_s_order = j.value("z_s_order", c.z_s_order);
    if (c.z_s_order != "noise_then_upsample" && c.z_s_order != "upsample_then_noise")
      return absl::InvalidArgumentError(
          absl::StrCat(path, ": z_s_order must be \"noise_then_upsample\" or \"upsample_then_noise\", got '",
                       c.z_s_order, "'"));
    for (const Json& s : j.at("stages")) {
      TinyStageConfig st;
      st.stage = s.at("stage").get<int>();
      st.resolution = s.at("resolution").get<int>();
      st.lower_resolution = s.at("lower_resolution").get<int>();
      st.channels = s.at("channels").get<std::vector<int>>();
      st.space_to_depth = s.at("space_to_depth").get<int>();
      st.prediction = s.value("prediction", "epsilon");
      st.attention_resolution = s.value("attention_resolution", 0);
      st.blocks = s.value("blocks", 1);
      if (st.blocks < 1 || st.blocks > 4)
        return absl::InvalidArgumentError(absl::StrCat(path, ": stages[].blocks must be in [1, 4], got ", st.blocks));
      if (st.attention_resolution < 0 || st.attention_resolution > st.resolution)
        return absl::InvalidArgumentError(
            absl::StrCat(path, ": stages[].attention_resolution must be in [0, resolution]"));
      if (st.attention_resolution > 0 && c.text_encoder != "tokens")
        return absl::InvalidArgumentError(
            absl::StrCat(path, ": stages[].attention_resolution needs text_encoder \"tokens\""));
      if (st.prediction != "epsilon" && st.prediction != "v")
        return absl::InvalidArgumentError(absl::StrCat(path, ": stages[].prediction must be epsilon or v"));
      c.stages.push_back(st);
    }
    if (j.contains("provenance")) {
      const Json& p = j["provenance"];
      c.command = p.value("command", "");
      c.seed = p.value("seed", uint64_t(0));
      c.trained_steps = p.value("trained_steps", std::vector<int>{});
      c.dataset_size = p.value("dataset_size", 0);
      c.held_out_captions = p.value("held_out_captions", std::vector<std::string>{});
    }
  } catch (const std::exception& e) {
    return absl::InvalidArgumentError(absl::StrCat(path, ": ", e.what()));
  }
  if (c.vocabulary.size() < 2 || c.vocabulary[0] != "<pad>" || c.vocabulary[1] != "<unk>")
    return absl::InvalidArgumentError(absl::StrCat(path, ": vocabulary must start with <pad>, <unk>"));
  if (c.stages.size() != 2 || c.stages[0].stage != 1 || c.stages[1].stage != 2 ||
      c.stages[1].lower_resolution != c.stages[0].resolution)
    return absl::InvalidArgumentError(absl::StrCat(path, ": stages must be [stage 1, stage 2 over stage 1]"));
  for (const TinyStageConfig& s : c.stages)
    if (s.channels.size() < 2 || s.space_to_depth < 1 || s.resolution % (s.space_to_depth << (s.channels.size() - 1)))
      return absl::InvalidArgumentError(
          absl::StrCat(path, ": stage ", s.stage, ": resolution must divide by space_to_depth * 2^levels"));
  if (c.augment_max < 1 || c.augment_max > c.num_timesteps)
    return absl::InvalidArgumentError(absl::StrCat(path, ": augment_max must be in [1, num_timesteps]"));
  if (c.max_tokens < 1 || c.text_width < 1 || c.cond_dim < 1 || c.num_timesteps < 2)
    return absl::InvalidArgumentError(absl::StrCat(path, ": max_tokens, text_width, cond_dim must be positive"));
  return c;
}

std::string DefaultTinyPriorFolder() {
  if (const char* env = std::getenv("PB_TINY_PRIOR"); env && *env) return env;
  return PB_TINY_PRIOR_DIR;
}

}  // namespace pb
