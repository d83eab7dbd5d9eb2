/** @file commands.h
 *  @brief The `paintbrush` subcommands; each returns the process exit code. */
#pragma once

namespace pb::cli {

int EditCommand(int argc, char** argv);
int PreviewCommand(int argc, char** argv);
int ScorerCommand(int argc, char** argv);
int RendererCommand(int argc, char** argv);
int CoordinatorCommand(int argc, char** argv);
int SubmitCommand(int argc, char** argv);
int WatchCommand(int argc, char** argv);
int EditsCommand(int argc, char** argv);
int CancelCommand(int argc, char** argv);
int HealthCommand(int argc, char** argv);
int TrainPriorCommand(int argc, char** argv);
int SamplePriorCommand(int argc, char** argv);
int EvalPriorCommand(int argc, char** argv);
int BenchEditsCommand(int argc, char** argv);

}  // namespace pb::cli
