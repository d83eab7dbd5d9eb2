/** @file run_command.h
 *  @brief Running a shell command from a test (real peers: exrheader, node, promtool, ...). */
#pragma once

#include <string>

namespace pb::test_support {

/// Runs `command` through the shell; returns its stdout and stderr together, and sets `status`
/// to its exit code (-1 when it did not exit normally or could not start).
std::string RunCommand(const std::string& command, int* status);

}  // namespace pb::test_support
