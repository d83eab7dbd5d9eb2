// Deliberately free of abseil: sentencepiece's header declares its own absl::string_view.
#include "scorer/sentencepiece_shim.h"

#include <sentencepiece_processor.h>

#include <algorithm>
#include <cstdio>
#include <string>
#include <vector>

struct PbSentencePiece {
  sentencepiece::SentencePieceProcessor processor;
};

namespace {

void CopyError(const std::string& message, char* error, size_t error_size) {
  if (error != nullptr && error_size > 0) std::snprintf(error, error_size, "%s", message.c_str());
}

}  // namespace

PbSentencePiece* PbSentencePieceLoad(const char* path, char* error, size_t error_size) {
  auto* model = new PbSentencePiece;
  const sentencepiece::util::Status status = model->processor.Load(path);
  if (!status.ok()) {
    CopyError(status.ToString(), error, error_size);
    delete model;
    return nullptr;
  }
  return model;
}

void PbSentencePieceFree(PbSentencePiece* model) { delete model; }

int PbSentencePieceEosId(const PbSentencePiece* model) { return model->processor.eos_id(); }

int PbSentencePiecePadId(const PbSentencePiece* model) { return model->processor.pad_id(); }

int64_t PbSentencePieceEncode(const PbSentencePiece* model, const char* text, size_t size, int* ids,
                              size_t capacity, char* error, size_t error_size) {
  std::vector<int> pieces;
  const sentencepiece::util::Status status =
      model->processor.Encode(std::string_view(text, size), &pieces);
  if (!status.ok()) {
    CopyError(status.ToString(), error, error_size);
    return -1;
  }
  std::copy_n(pieces.begin(), std::min(pieces.size(), capacity), ids);
  return int64_t(pieces.size());
}
