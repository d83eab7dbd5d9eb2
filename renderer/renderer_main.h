/** @file renderer_main.h
 *  @brief The renderer process put together: a RendererServer on HOST:PORT with /metrics,
 *  served until a signal, then drained. `paintbrush renderer` only reads its flags into
 *  RendererProcessOptions (and hands in the model-config decoder, which lives above renderer/). */
#pragma once

#include <signal.h>

#include <string>

#include "common/grpc_server.h"
#include "common/status.h"
#include "renderer/renderer_server.h"

namespace pb {

struct RendererProcessOptions {
  ListenAddress listen;
  RendererServerOptions server;  // its metrics_address is filled in from `listen`
};

/// Starts the server, prints "renderer listening on HOST:PORT metrics HOST:MPORT", serves until
/// one of `signals` (blocked in every thread) arrives, and drains.
absl::Status RunRenderer(RendererProcessOptions options, const sigset_t& signals);

}  // namespace pb
