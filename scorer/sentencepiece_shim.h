/** @file sentencepiece_shim.h
 *  @brief A C interface to libsentencepiece, built as the module libpb_sentencepiece_shim.so
 *  and loaded by text_encoder.cc with dlopen(RTLD_LOCAL | RTLD_DEEPBIND).
 *
 *  Why: Debian's libsentencepiece 0.1.97 bundles protobuf-lite and exports its symbols. Linked
 *  into a process that also loads libprotobuf.so.32 (LibTorch, gRPC), the two copies interpose
 *  on each other and the process crashes in protobuf's static initialisation. Loaded with its
 *  own symbol scope, sentencepiece uses its copy and everything else the system one. */
#pragma once

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

typedef struct PbSentencePiece PbSentencePiece;

/// Loads a sentencepiece model; null on failure, with a message in `error`.
PbSentencePiece* PbSentencePieceLoad(const char* path, char* error, size_t error_size);
void PbSentencePieceFree(PbSentencePiece* model);
/// The model's special ids; -1 when the model defines none.
int PbSentencePieceEosId(const PbSentencePiece* model);
int PbSentencePiecePadId(const PbSentencePiece* model);
/// Encodes `size` bytes of `text`, writes up to `capacity` ids and returns how many there are
/// (possibly more than `capacity`); -1 on failure, with a message in `error`.
int64_t PbSentencePieceEncode(const PbSentencePiece* model, const char* text, size_t size, int* ids,
                              size_t capacity, char* error, size_t error_size);

#ifdef __cplusplus
}  // extern "C"
#endif
