// paintbrush: one binary, one subcommand per process or job.
#include <cstdio>
#include <cstring>
#include <string>

#include "common/allocator.h"
#include "tools/cli/commands.h"

namespace {

struct Command {
  const char* name;
  int (*run)(int, char**);
  const char* summary;
};

constexpr Command kCommands[] = {
    {"edit", pb::cli::EditCommand, "run one local edit end to end in this process"},
    {"preview", pb::cli::PreviewCommand, "turntable contact sheet of a mesh (or an edit's result.glb)"},
    {"scorer", pb::cli::ScorerCommand, "serve one cascade stage over gRPC (batching, health, metrics)"},
    {"renderer", pb::cli::RendererCommand, "serve edits' renderers/optimizers over gRPC (several per process)"},
    {"coordinator", pb::cli::CoordinatorCommand, "serve EditService: many edits over renderer and scorer pools"},
    {"submit", pb::cli::SubmitCommand, "send an edit to a coordinator (--wait --out DIR: follow it, fetch results)"},
    {"watch", pb::cli::WatchCommand, "follow an edit on a coordinator with a progress bar"},
    {"edits", pb::cli::EditsCommand, "list a coordinator's edits"},
    {"cancel", pb::cli::CancelCommand, "cancel an edit on a coordinator"},
    {"health", pb::cli::HealthCommand, "ask a server's gRPC health once, TLS too (exec probes)"},
    {"train-prior", pb::cli::TrainPriorCommand, "train the tiny cascaded prior (scorer type tiny) from scratch"},
    {"sample-prior", pb::cli::SamplePriorCommand, "sample images from the tiny prior through both stages"},
    {"eval-prior", pb::cli::EvalPriorCommand, "zero-shot caption classification of held-out renders by the tiny prior"},
    {"bench-edits", pb::cli::BenchEditsCommand, "held-out local-edit benchmark: SDS, CSD and ablations"},
};

void PrintHelp() {
  std::printf("usage: paintbrush <command> [flags]\n\n"
              "Paints text-described local textures onto 3D meshes (3D Paintbrush, CVPR 2024).\n\ncommands:\n");
  for (const Command& c : kCommands) std::printf("  %-12s %s\n", c.name, c.summary);
  std::printf("\n`paintbrush <command> --help` lists a command's flags.\n");
}


}  // namespace

int main(int argc, char** argv) {
  pb::KeepLargeAllocationsMapped();
  if (argc < 2 || !std::strcmp(argv[1], "--help") || !std::strcmp(argv[1], "-h") || !std::strcmp(argv[1], "help")) {
    PrintHelp();
    return argc < 2 ? 2 : 0;
  }
  for (const Command& c : kCommands)
    if (argv[1] == std::string(c.name)) return c.run(argc, argv);
  std::fprintf(stderr, "paintbrush: unknown command \"%s\"\n\n", argv[1]);
  PrintHelp();
  return 2;
}
