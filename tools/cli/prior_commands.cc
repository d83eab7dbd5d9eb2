// `paintbrush train-prior`, `sample-prior` and `eval-prior`: the tiny cascaded prior.
#include <algorithm>
#include <atomic>
#include <csignal>
#include <cstdio>
#include <filesystem>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "common/atomic_file.h"
#include "common/image_io.h"
#include "common/progress.h"
#include "prior/edit_benchmark.h"
#include "prior/pattern_drawing.h"
#include "prior/prior_dataset.h"
#include "prior/prior_evaluation.h"
#include "prior/prior_sampler.h"
#include "prior/prior_training.h"
#include "renderer/preview.h"
#include "scorer/tiny_prior.h"
#include "scorer/tiny_stage.h"
#include "tools/cli/args.h"
#include "tools/cli/commands.h"

namespace pb::cli {
namespace {

std::atomic<bool> g_stop{false};
void OnSignal(int) { g_stop = true; }

int Fail(int code, const absl::Status& st, const char* command) {
  std::fprintf(stderr, "paintbrush %s: %s\n", command, std::string(st.message()).c_str());
  return code;
}

Image ToImage(const ImageBatch& b, int i) {
  Image img(b.width, b.height, 3);
  const float* p = b.image(i);
  const size_t plane = size_t(b.width) * b.height;
  for (size_t k = 0; k < plane; ++k)
    for (int c = 0; c < 3; ++c) img.data[k * 3 + c] = p[c * plane + k];
  return img;
}

Image Upscale(const Image& src, int size) {
  Image out(size, size, src.channels);
  for (int y = 0; y < size; ++y)
    for (int x = 0; x < size; ++x)
      for (int c = 0; c < src.channels; ++c)
        out.at(x, y, c) = src.at(x * src.width / size, y * src.height / size, c);
  return out;
}

// Per prompt: a row of base-stage samples (nearest-upscaled) over a row of stage-2 samples.
absl::Status WriteSampleGrid(const std::string& folder, const std::vector<std::string>& prompts, int count,
                             const PriorSampleOptions& options, const std::string& png) {
  std::vector<Image> tiles;
  std::string legend;
  for (size_t p = 0; p < prompts.size(); ++p) {
    PriorSampleOptions o = options;
    o.seed = options.seed + p;
    ASSIGN_OR_RETURN(const std::vector<ImageBatch> images, SampleTinyPrior(folder, prompts[p], count, o));
    const int size = images[1].width;
    for (int i = 0; i < count; ++i) tiles.push_back(Upscale(ToImage(images[0], i), size));
    for (int i = 0; i < count; ++i) tiles.push_back(ToImage(images[1], i));
    absl::StrAppend(&legend, "rows ", 2 * p + 1, "-", 2 * p + 2, " (stage 1, stage 2): ", prompts[p], "\n");
  }
  RETURN_IF_ERROR(WritePng(png, ContactSheet(tiles, count)));
  return WriteFileAtomic(png + ".txt", legend);
}

std::vector<std::string> HeldOutCaptions(const std::vector<BenchTask>& tasks) {
  std::vector<std::string> captions;
  for (const BenchTask& t : tasks) captions.push_back(TaskTexturePrompt(t));
  return captions;
}

}  // namespace

int TrainPriorCommand(int argc, char** argv) {
  Args args("train-prior",
            "Trains the tiny cascaded prior (16x16 base, 64x64 super-resolution) from scratch on\n"
            "captioned builtin:creature renders; resumes from OUT/checkpoint when it exists.\n"
            "Writes OUT/prior.json, stage1.pt, stage2.pt, log.csv and samples.png.");
  args.Value("out", "DIR", "output folder (the weights folder of scorer type tiny)")
      .Value("seed", "S", "seed of the data, the initial weights and every draw", "0")
      .Value("arch", "NAME", "architecture: v1 (FiLM from the averaged prompt), v2 (per-token cross-attention, v in both stages), v3 (v2, stage 2 attending at 16x16 too), v4 (v2, two blocks per level in stage 2) or v5 (v2, stage 2 at full resolution)", "v1")
      .Value("init", "DIR", "warm start (first run only): a prior folder whose weights initialize the same-named ones")
      .Value("init-stages", "LIST", "the stages --init warm-starts (1, 2 or 1,2); the others start fresh", "1,2")
      .Value("examples", "N", "training renders", "40000")
      .Value("mesh-seeds", "N", "creatures: builtin:creature seeds [0, N)", "400")
      .Value("steps1", "N", "base-stage optimizer steps (0 with --init: keep its stage 1)", "6000")
      .Value("steps2", "N", "super-resolution-stage optimizer steps (0 with --init: keep its stage 2)", "7000")
      .Value("batch1", "N", "base-stage batch", "64")
      .Value("batch2", "N", "super-resolution-stage batch", "32")
      .Value("lr", "X", "peak learning rate (AdamW, warmup then cosine)", "0.001")
      .Value("augment-max", "S", "stage 2 sees its low-resolution image noised at s < S", "400")
      .Value("detail-weight", "X", "stage 2: extra loss weight on the error's detail band (what the low-resolution image lacks)", "0")
      .Value("texture-fraction", "F", "share of texture-look renders (the localization and background looks split the rest)", "0.5")
      .Value("checkpoint-every", "N", "steps between checkpoints", "500")
      .Value("threads-per-stage", "N", "intra-op threads of each stage's trainer", "1")
      .Value("held-out", "FILE", "another bench-edits task list whose prompts are kept out of training")
      .Switch("quiet", "no progress bar");
  if (absl::Status st = args.Parse(argc, argv); !st.ok()) return Fail(2, st, "train-prior");
  if (args.help()) {
    std::printf("%s", args.Usage().c_str());
    return 0;
  }
  if (args.Get("out").empty()) return Fail(2, absl::InvalidArgumentError("--out DIR is required"), "train-prior");
  PriorDatasetOptions data_options;
  PriorTrainingOptions options;
  options.out = args.Get("out");
  options.architecture = args.Get("arch");
  if (options.architecture != "v1" && options.architecture != "v2" && options.architecture != "v3" &&
      options.architecture != "v4" && options.architecture != "v5")
    return Fail(2, absl::InvalidArgumentError(absl::StrCat("--arch: \"", options.architecture, "\" is not v1, v2, v3, v4 or v5")), "train-prior");
  options.init_from = args.Get("init");
  const std::string init_stages = args.Get("init-stages");
  if (init_stages == "1" || init_stages == "2" || init_stages == "1,2")
    options.init_stages = init_stages == "1" ? std::vector<int>{1} : init_stages == "2" ? std::vector<int>{2} : std::vector<int>{1, 2};
  else
    return Fail(2, absl::InvalidArgumentError(absl::StrCat("--init-stages: \"", init_stages, "\" is not 1, 2 or 1,2")), "train-prior");
  auto seed = args.GetInt("seed", 0, 1 << 30);
  auto examples = args.GetInt("examples", 16, 1 << 22);
  auto mesh_seeds = args.GetInt("mesh-seeds", 1, 100000);
  auto steps1 = args.GetInt("steps1", 0, 1 << 24), steps2 = args.GetInt("steps2", 0, 1 << 24);
  auto batch1 = args.GetInt("batch1", 1, 4096), batch2 = args.GetInt("batch2", 1, 4096);
  auto every = args.GetInt("checkpoint-every", 1, 1 << 24);
  auto threads = args.GetInt("threads-per-stage", 1, 256);
  auto lr = args.GetDouble("lr");
  auto detail_weight = args.GetDouble("detail-weight"), texture_fraction = args.GetDouble("texture-fraction");
  auto augment_max = args.GetInt("augment-max", 1, 1000);
  for (const absl::Status& st : {seed.status(), examples.status(), mesh_seeds.status(), steps1.status(),
                                 steps2.status(), batch1.status(), batch2.status(), every.status(),
                                 threads.status(), lr.status(), augment_max.status(), detail_weight.status(),
                                 texture_fraction.status()})
    if (!st.ok()) return Fail(2, st, "train-prior");
  if (!(*detail_weight >= 0)) return Fail(2, absl::InvalidArgumentError("--detail-weight must be >= 0"), "train-prior");
  if (!(*texture_fraction > 0 && *texture_fraction < 1))
    return Fail(2, absl::InvalidArgumentError("--texture-fraction must be in (0, 1)"), "train-prior");
  if (!(*lr > 0 && *lr < 1)) return Fail(2, absl::InvalidArgumentError("--lr must be in (0, 1)"), "train-prior");
  if ((*steps1 == 0 || *steps2 == 0) && options.init_from.empty())
    return Fail(2, absl::InvalidArgumentError(absl::StrCat("--steps", *steps1 == 0 ? 1 : 2,
                                                           " 0 keeps a warm start's stage: it needs --init DIR")),
                "train-prior");
  options.steps = {*steps1, *steps2};
  // Before the renders (minutes): the warm start's folder must fit the architecture.
  if (absl::Status st = CheckWarmStart(options); !st.ok()) return Fail(2, st, "train-prior");
  absl::StatusOr<std::vector<BenchTask>> tasks = ParseBenchTasks(DefaultBenchTasksJson(), "default tasks");
  if (!tasks.ok()) return Fail(1, tasks.status(), "train-prior");
  if (args.Has("held-out")) {
    absl::StatusOr<std::string> text = ReadFile(args.Get("held-out"));
    if (!text.ok()) return Fail(2, text.status(), "train-prior");
    absl::StatusOr<std::vector<BenchTask>> more = ParseBenchTasks(*text, args.Get("held-out"));
    if (!more.ok()) return Fail(2, more.status(), "train-prior");
    tasks->insert(tasks->end(), more->begin(), more->end());
  }
  data_options.examples = *examples;
  data_options.mesh_seeds = *mesh_seeds;
  data_options.seed = uint64_t(*seed);
  data_options.texture_fraction = *texture_fraction;
  data_options.localization_fraction = (1 - *texture_fraction) / 2;
  data_options.held_out_captions = HeldOutCaptions(*tasks);
  options.seed = uint64_t(*seed);
  options.batch = {*batch1, *batch2};
  options.learning_rate = *lr;
  options.augment_max = *augment_max;
  options.detail_weight = *detail_weight;
  options.checkpoint_every = *every;
  options.threads_per_stage = *threads;
  options.quiet = args.On("quiet");
  std::vector<std::string> words(argv + 1, argv + argc);
  options.command = absl::StrCat("paintbrush ", absl::StrJoin(words, " "));

  std::fprintf(stderr, "rendering %d captioned views of %d creatures...\n", *examples, *mesh_seeds);
  absl::StatusOr<PriorDataset> data = MakePriorDataset(data_options);
  if (!data.ok()) return Fail(1, data.status(), "train-prior");
  // What the prior learns from, for a person to check: the first 32 renders and their captions.
  {
    std::vector<Image> tiles;
    std::string legend;
    const int R = data->resolution;
    for (int i = 0; i < std::min(32, data->size()); ++i) {
      Image img(R, R, 3);
      for (size_t k = 0; k < img.data.size(); ++k) img.data[k] = data->pixels[size_t(i) * R * R * 3 + k] / 255.f;
      tiles.push_back(std::move(img));
      absl::StrAppend(&legend, "row ", i / 8 + 1, " column ", i % 8 + 1, ": ", data->captions[i], "\n");
    }
    const std::string png = (std::filesystem::path(options.out) / "data.png").string();
    if (absl::Status st = EnsureWritableDir(options.out); !st.ok()) return Fail(1, st, "train-prior");
    if (absl::Status st = WritePng(png, ContactSheet(tiles, 8)); !st.ok()) return Fail(1, st, "train-prior");
    if (absl::Status st = WriteFileAtomic(png + ".txt", legend); !st.ok()) return Fail(1, st, "train-prior");
  }
  PriorTrainingData training;
  training.resolution = data->resolution;
  training.pixels = &data->pixels;
  training.captions = &data->captions;
  training.held_out_captions = data_options.held_out_captions;
  std::signal(SIGINT, OnSignal);
  std::signal(SIGTERM, OnSignal);
  if (absl::Status st = TrainTinyPrior(training, options, [] { return g_stop.load(); }); !st.ok())
    return Fail(st.code() == absl::StatusCode::kCancelled ? 3 : 1, st, "train-prior");
  const std::vector<std::string> prompts = {
      "a 3d render of a gray creature with yellow tail", "a 3d render of a creature with yellow head",
      "a 3d render of a gray creature with blue striped body", "a 3d render of a gray creature with red legs"};
  const std::string png = (std::filesystem::path(options.out) / "samples.png").string();
  if (absl::Status st = WriteSampleGrid(options.out, prompts, 6, PriorSampleOptions{}, png); !st.ok())
    return Fail(1, st, "train-prior");
  std::printf("wrote %s (prior.json, stage1.pt, stage2.pt, log.csv, samples.png)\n", options.out.c_str());
  return 0;
}

int SamplePriorCommand(int argc, char** argv) {
  Args args("sample-prior",
            "Samples the tiny prior through both stages (DDIM, classifier-free guidance) and writes\n"
            "a grid: per prompt a row of 16x16 base samples (upscaled) over a row of 64x64 ones.");
  args.Value("weights", "DIR", "prior folder", DefaultTinyPriorFolder())
      .Value("prompt", "TEXT", "prompt; several separated by '|'", "a 3d render of a gray creature with yellow tail")
      .Value("count", "N", "samples per prompt", "8")
      .Value("steps", "N", "DDIM steps per stage", "50")
      .Value("guidance", "G", "guidance scale (default: prior.json's)", "-1")
      .Value("augment", "S", "noise level of the base image given to stage 2", "100")
      .Value("seed", "S", "sampling seed", "0")
      .Value("out", "PNG", "grid to write (and PNG.txt naming the rows)", "samples.png");
  if (absl::Status st = args.Parse(argc, argv); !st.ok()) return Fail(2, st, "sample-prior");
  if (args.help()) {
    std::printf("%s", args.Usage().c_str());
    return 0;
  }
  auto count = args.GetInt("count", 1, 64), steps = args.GetInt("steps", 1, 1000),
       augment = args.GetInt("augment", 0, 999), seed = args.GetInt("seed", 0, 1 << 30);
  auto guidance = args.GetDouble("guidance");
  for (const absl::Status& st : {count.status(), steps.status(), augment.status(), seed.status(), guidance.status()})
    if (!st.ok()) return Fail(2, st, "sample-prior");
  PriorSampleOptions o;
  o.steps = *steps;
  o.guidance_scale = *guidance;
  o.augment_level = *augment;
  o.seed = uint64_t(*seed);
  const std::vector<std::string> prompts = absl::StrSplit(args.Get("prompt"), '|', absl::SkipWhitespace());
  if (prompts.empty()) return Fail(2, absl::InvalidArgumentError("--prompt: no prompt"), "sample-prior");
  if (absl::Status st = WriteSampleGrid(args.Get("weights"), prompts, *count, o, args.Get("out")); !st.ok())
    return Fail(1, st, "sample-prior");
  std::printf("wrote %s (%zu prompts x %d samples)\n", args.Get("out").c_str(), prompts.size(), *count);
  return 0;
}

int EvalPriorCommand(int argc, char** argv) {
  RegisterTinyBackend();
  Args args("eval-prior",
            "Measures the tiny prior on its own: zero-shot caption classification of held-out renders\n"
            "(unseen creatures) the diffusion-classifier way. For each render the caption whose mean\n"
            "denoising error over fixed (t, noise) draws is lowest wins, among the captions that differ\n"
            "from the true one in one attribute (part, colour or pattern). Stage 2 is given the true\n"
            "low-resolution image. Prints a Markdown table of accuracies, then the accuracy by the\n"
            "painted part and each attribute's confusion matrix per stage; then whether stage 2 draws\n"
            "the patterns: the pattern score of its samples over the true low-resolution image of\n"
            "held-out patterned renders (docs/tiny-prior.md).");
  args.Value("weights", "DIR", "prior folder", DefaultTinyPriorFolder())
      .Value("renders", "N", "renders per look (texture, localization, background)", "20")
      .Value("draws", "N", "(t, noise) draws per render", "8")
      .Value("seed", "S", "seed of the renders and draws", "0")
      .Value("drawings", "N", "renders per pattern whose stage-2 samples are scored (0: none)", "20")
      .Value("drawing-samples", "N", "stage-2 samples per drawing render", "4")
      .Value("drawing-guidance", "G", "the drawings' guidance scale (default prior.json's)")
      .Value("drawing-augment", "S", "noise level of the low-resolution image the drawings are given", "100")
      .Value("threads", "N", "CPU threads (0 = all cores)", "0");
  if (absl::Status st = args.Parse(argc, argv); !st.ok()) return Fail(2, st, "eval-prior");
  if (args.help()) {
    std::printf("%s", args.Usage().c_str());
    return 0;
  }
  auto renders = args.GetInt("renders", 0, 100000), draws = args.GetInt("draws", 1, 64),
       seed = args.GetInt("seed", 0, 1 << 30), threads = args.GetInt("threads", 0, 256),
       drawings = args.GetInt("drawings", 0, 100000), drawing_samples = args.GetInt("drawing-samples", 1, 256),
       drawing_augment = args.GetInt("drawing-augment", 0, 999);
  for (const absl::Status& st : {renders.status(), draws.status(), seed.status(), threads.status(), drawings.status(),
                                 drawing_samples.status(), drawing_augment.status()})
    if (!st.ok()) return Fail(2, st, "eval-prior");
  if (*renders == 0 && *drawings == 0)
    return Fail(2, absl::InvalidArgumentError("--renders 0 and --drawings 0 leave nothing to measure"), "eval-prior");
  absl::StatusOr<TinyPriorConfig> prior = ReadTinyPriorConfig(args.Get("weights"));
  if (!prior.ok()) return Fail(2, prior.status(), "eval-prior");
  if (*renders > 0) {
    std::vector<std::unique_ptr<CascadeStage>> stages;
    for (int s = 1; s <= 2; ++s) {
      StageConfig c;
      c.type = "tiny";
      c.stage = s;
      c.resolution = prior->stages[s - 1].resolution;
      c.lower_resolution = prior->stages[s - 1].lower_resolution;
      c.schedule = prior->schedule;
      // Guidance 0: the residual is the conditional prediction's error, what a classifier compares.
      c.params = {{"weights", args.Get("weights")}, {"guidance_scale", "0"}, {"num_threads", args.Get("threads")}};
      absl::StatusOr<std::unique_ptr<CascadeStage>> stage = CreateStage(c);
      if (!stage.ok()) return Fail(1, stage.status(), "eval-prior");
      stages.push_back(std::move(stage).value());
    }
    PriorEvalOptions o;
    o.renders_per_look = *renders;
    o.draws = *draws;
    o.seed = uint64_t(*seed);
    ProgressBar bar("eval-prior classify", 3 * o.renders_per_look);
    o.progress = [&](int done, int) { bar.Update(done); };
    absl::StatusOr<std::vector<AttributeAccuracy>> results = EvaluatePrior(*stages[0], *stages[1], o);
    if (!results.ok()) return Fail(1, results.status(), "eval-prior");
    bar.Finish();
    std::printf("%s\n%s\n", PriorEvalTable(*results).c_str(), PriorEvalDetails(*results).c_str());
  }
  if (*drawings > 0) {
    DrawingEvalOptions d;
    d.renders_per_pattern = *drawings;
    d.samples = *drawing_samples;
    d.seed = uint64_t(*seed);
    d.sampling.threads = *threads;
    d.sampling.augment_level = *drawing_augment;
    if (args.Has("drawing-guidance")) {
      absl::StatusOr<double> g = args.GetDouble("drawing-guidance");
      if (!g.ok()) return Fail(2, g.status(), "eval-prior");
      if (!(*g >= 0)) return Fail(2, absl::InvalidArgumentError("--drawing-guidance must be >= 0"), "eval-prior");
      d.sampling.guidance_scale = *g;
    }
    ProgressBar bar("eval-prior draw", 3 * d.renders_per_pattern);
    d.progress = [&](int done, int) { bar.Update(done); };
    absl::StatusOr<std::vector<PatternDrawing>> drawn = EvaluatePatternDrawing(args.Get("weights"), d);
    if (!drawn.ok()) return Fail(1, drawn.status(), "eval-prior");
    bar.Finish();
    std::printf("%s", PatternDrawingTable(*drawn).c_str());
  }
  return 0;
}

}  // namespace pb::cli
