/** @file scorer_main.h
 *  @brief The scorer process put together: every backend registered, one cascade stage's
 *  ScorerServer on HOST:PORT with /metrics, served until a signal (or until loading the model
 *  fails), then drained. `paintbrush scorer` only reads its flags into ScorerProcessOptions. */
#pragma once

#include <signal.h>

#include <string>

#include "common/grpc_server.h"
#include "common/status.h"
#include "scorer/cascade_stage.h"
#include "scorer/scorer_server.h"

namespace pb {

struct ScorerProcessOptions {
  ListenAddress listen;
  StageConfig stage;     // the backend, made on the server's loading thread
  ScorerServerOptions server;  // its metrics_address is filled in from `listen`
};

/// The signals RunScorer waits for: SIGTERM, SIGINT, and SIGUSR1, with which it wakes itself
/// when loading fails. Blocked in the calling thread; call before any thread exists.
sigset_t BlockScorerSignals();

/// Starts the server, prints "scorer listening on HOST:PORT metrics HOST:MPORT", and serves
/// until one of `signals` (from BlockScorerSignals) arrives; then drains. The error of a model
/// that fails to load, unless a signal came first.
absl::Status RunScorer(ScorerProcessOptions options, const sigset_t& signals);

}  // namespace pb
