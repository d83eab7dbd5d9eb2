/** @file coordinator_main.h
 *  @brief The coordinator process put together: scorer pools for any number of cascade stages,
 *  the scheduler, metrics and the EditService, served until a signal. `paintbrush coordinator`
 *  only reads its flags into CoordinatorProcessOptions. */
#pragma once

#include <signal.h>

#include <string>
#include <vector>

#include "common/grpc_server.h"
#include "common/status.h"
#include "coordinator/coordinator_server.h"
#include "coordinator/edit_scheduler.h"
#include "scorer/scorer_client.h"

namespace pb {

struct CoordinatorProcessOptions {
  ListenAddress listen;
  /// One scorer address list (or dns:/// name) per cascade stage, stage 1 first.
  std::vector<std::string> stage_addresses;
  ClientOptions scorer;
  SchedulerOptions scheduler;  // its `stages` are filled in from stage_addresses
  CoordinatorServerOptions server;
};

/// Connects every stage's pool (trying again while the scorers load), starts the scheduler,
/// metrics and EditService, prints "coordinator listening on HOST:PORT metrics HOST:MPORT",
/// then serves until one of `signals` (blocked in every thread) arrives, and drains: running
/// edits checkpoint and stay unfinished. OK also when a signal came while connecting.
absl::Status RunCoordinator(CoordinatorProcessOptions options, const sigset_t& signals);

}  // namespace pb
