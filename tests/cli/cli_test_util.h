/** @file cli_test_util.h
 *  @brief Fixtures for the end-to-end tests: real subprocesses (`paintbrush`, exrheader, node)
 *  with captured output, scratch folders and a tiny CPU edit shared by the tests. */
#pragma once

#include <sys/types.h>

#include <cstdint>
#include <cstdio>
#include <string>
#include <vector>
#include "tests/support/scratch_dir.h"

namespace pb::cli_test {

/// How a subprocess ended and what it printed.
struct CommandResult {
  int exit_code = -1;  // -1 when it did not exit normally
  int signal = 0;      // the signal that ended it, 0 if none
  std::string out, err;
};

/// A child process with stdin from /dev/null and stdout / stderr captured in temporary files;
/// argv[0] is looked up in PATH. A child that cannot be started exits with code 127.
class Subprocess {
 public:
  explicit Subprocess(const std::vector<std::string>& argv);
  ~Subprocess();  // kills and reaps a child still running
  Subprocess(const Subprocess&) = delete;
  Subprocess& operator=(const Subprocess&) = delete;

  /// Whether the child has not ended yet (a stopped child is running).
  bool running();
  void Pause();     // SIGSTOP
  void Continue();  // SIGCONT
  void Kill();      // SIGKILL
  /// Waits for the child to end.
  CommandResult Wait();

 private:
  pid_t pid_ = -1;
  bool reaped_ = false;
  int status_ = 0;
  std::FILE* out_ = nullptr;
  std::FILE* err_ = nullptr;
};

/// Runs `argv` to completion.
CommandResult RunCommand(const std::vector<std::string>& argv);
/// Runs every command at once (the CPU is mostly idle while each loads its libraries).
std::vector<CommandResult> RunCommands(const std::vector<std::vector<std::string>>& commands);

/// The `paintbrush` binary of this build, and a command line running it with `args`.
std::string PaintbrushPath();
std::vector<std::string> Paintbrush(const std::vector<std::string>& args);
CommandResult RunPaintbrush(const std::vector<std::string>& args);

using test_support::ScratchDir;

/// Relative paths of the regular files under `dir` (recursively), sorted; empty if it is missing.
std::vector<std::string> ListFiles(const std::string& dir);
/// The file's bytes, or "" when it cannot be read.
std::string ReadBytes(const std::string& path);

/// The files every finished edit writes into its --out folder.
const std::vector<std::string>& EditOutputFiles();

/// Flags of a tiny CPU edit: fast preset, 6 steps with a checkpoint every 3, 2 views, 16 / 32 px
/// stages, 16-wide fields, 64 px export, 2 progress rows. `extra` flags come last.
std::vector<std::string> TinyEditArgs(const std::string& out, uint64_t seed,
                                      const std::vector<std::string>& extra = {});

/// The output folder of a tiny edit with `seed`, run once per test process and kept until it
/// exits; "" (after a test failure) when the run failed.
std::string SharedTinyEdit(uint64_t seed);

}  // namespace pb::cli_test
