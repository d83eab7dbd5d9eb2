/** @file process_signals.h
 *  @brief How every paintbrush server process stops: SIGTERM and SIGINT are blocked before any
 *  thread exists, so that no thread is interrupted, and one thread waits for them and drains. */
#pragma once

#include <signal.h>

#include <initializer_list>

namespace pb {

/// Blocks SIGTERM, SIGINT and `extra` in the calling thread and so in every thread it starts
/// later; returns the set for WaitForSignal. Call first in main, before any thread exists.
sigset_t BlockTerminationSignals(std::initializer_list<int> extra = {});

/// Waits until one of `signals` (blocked) arrives; returns it (-1 for an invalid set).
int WaitForSignal(const sigset_t& signals);

}  // namespace pb
