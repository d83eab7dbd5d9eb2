#include "common/structured_text.h"

#include <yaml-cpp/eventhandler.h>
#include <yaml-cpp/yaml.h>

#include <map>
#include <set>
#include <sstream>
#include <utility>
#include <vector>

#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"

namespace pb {
namespace {

using Json = nlohmann::ordered_json;

// Thrown from inside the parsers' callbacks, caught at the entry points.
struct TextError {
  std::string message;
};

absl::Status CheckSize(std::string_view text, const std::string& source, const TextLimits& limits) {
  if (int64_t(text.size()) > limits.max_bytes)
    return absl::InvalidArgumentError(
        absl::StrCat(source, ": ", text.size(), " bytes is over the limit of ", limits.max_bytes, " bytes"));
  return absl::OkStatus();
}

// nlohmann prefixes "[json.exception.parse_error.101] "; the rest says line, column and why.
std::string JsonWhat(const std::exception& e) {
  std::string what = e.what();
  if (absl::StartsWith(what, "[json.exception.")) {
    const size_t close = what.find("] ");
    if (close != std::string::npos) what.erase(0, close + 2);
  }
  return what;
}

// Counts nodes (every object, array and scalar) of a finished JSON value.
int64_t CountNodes(const Json& j) {
  int64_t n = 1;
  if (j.is_structured())
    for (const auto& v : j) n += CountNodes(v);
  return n;
}

std::string Where(const YAML::Mark& mark) { return absl::StrCat("line ", mark.line + 1, ", column ", mark.column + 1); }

// Builds JSON from yaml-cpp's events with an explicit stack, so depth, node count and alias
// expansion are checked as the parser goes, before any of them can grow without bound.
class YamlToJson : public YAML::EventHandler {
 public:
  YamlToJson(std::string source, const TextLimits& limits) : source_(std::move(source)), limits_(limits) {}

  Json Take() { return std::move(root_); }
  bool has_document() const { return documents_ > 0; }

  void OnDocumentStart(const YAML::Mark& mark) override {
    if (++documents_ > 1) Fail(mark, "more than one YAML document (---); a config is one document");
  }
  void OnDocumentEnd() override {}

  void OnNull(const YAML::Mark& mark, YAML::anchor_t anchor) override { Add(mark, nullptr, anchor); }

  void OnAlias(const YAML::Mark& mark, YAML::anchor_t anchor) override {
    if (open_anchors_.count(anchor)) Fail(mark, "an alias refers to the node that contains it (a cycle)");
    auto it = anchors_.find(anchor);
    if (it == anchors_.end()) Fail(mark, "an alias names an unknown anchor");
    Count(mark, it->second.second);
    Add(mark, it->second.first, YAML::NullAnchor, /*counted=*/true);
  }

  void OnScalar(const YAML::Mark& mark, const std::string& tag, YAML::anchor_t anchor,
                const std::string& value) override {
    if (absl::Status st = CheckUtf8(value, absl::StrCat(source_, ": ", Where(mark))); !st.ok())
      throw TextError{std::string(st.message())};
    // Plain scalars carry the tag "?"; quoted ones "!", explicit tags (!!str) their own: text.
    Add(mark, tag == "?" || tag.empty() ? PlainScalar(value) : Json(value), anchor);
  }

  void OnSequenceStart(const YAML::Mark& mark, const std::string&, YAML::anchor_t anchor,
                       YAML::EmitterStyle::value) override {
    Open(mark, Json::array(), anchor);
  }
  void OnSequenceEnd() override { Close(); }
  void OnMapStart(const YAML::Mark& mark, const std::string&, YAML::anchor_t anchor,
                  YAML::EmitterStyle::value) override {
    Open(mark, Json::object(), anchor);
  }
  void OnMapEnd() override { Close(); }

 private:
  struct Frame {
    Json value;
    YAML::anchor_t anchor;
    YAML::Mark mark;
    bool have_key = false;
    std::string key;
  };

  [[noreturn]] void Fail(const YAML::Mark& mark, const std::string& why) {
    throw TextError{absl::StrCat(source_, ": ", Where(mark), ": ", why)};
  }

  void Count(const YAML::Mark& mark, int64_t n) {
    nodes_ += n;
    if (nodes_ > limits_.max_nodes)
      Fail(mark, absl::StrCat("more than ", limits_.max_nodes, " nodes (aliases included); the limit is ",
                              limits_.max_nodes));
  }

  static Json PlainScalar(const std::string& s) {
    if (s.empty() || s == "~" || s == "null" || s == "Null" || s == "NULL") return nullptr;
    if (s == "true" || s == "True" || s == "TRUE") return true;
    if (s == "false" || s == "False" || s == "FALSE") return false;
    if (int64_t i = 0; absl::SimpleAtoi(s, &i)) return i;
    if (uint64_t u = 0; absl::SimpleAtoi(s, &u)) return u;
    // Digits required: YAML spells infinity and NaN .inf and .nan, a plain "nan" is text.
    if (double d = 0; s.find_first_of("0123456789") != std::string::npos && absl::SimpleAtod(s, &d)) return d;
    return s;
  }

  void Open(const YAML::Mark& mark, Json value, YAML::anchor_t anchor) {
    if (!stack_.empty() && stack_.back().value.is_object() && !stack_.back().have_key)
      Fail(mark, "a mapping key must be a plain value, not a list or mapping (an unclosed '[' or '{'?)");
    if (int(stack_.size()) >= limits_.max_depth)
      Fail(mark, absl::StrCat("nested deeper than ", limits_.max_depth, " levels"));
    Count(mark, 1);
    if (anchor != YAML::NullAnchor) open_anchors_.insert(anchor);
    stack_.push_back(Frame{std::move(value), anchor, mark});
  }

  void Close() {
    Frame f = std::move(stack_.back());
    stack_.pop_back();
    if (f.anchor != YAML::NullAnchor) open_anchors_.erase(f.anchor);
    Add(f.mark, std::move(f.value), f.anchor, /*counted=*/true);
  }

  void Add(const YAML::Mark& mark, Json value, YAML::anchor_t anchor, bool counted = false) {
    if (!counted) Count(mark, 1);
    if (anchor != YAML::NullAnchor) anchors_[anchor] = {value, CountNodes(value)};
    if (stack_.empty()) {
      root_ = std::move(value);
      return;
    }
    Frame& parent = stack_.back();
    if (parent.value.is_array()) {
      parent.value.push_back(std::move(value));
      return;
    }
    if (!parent.have_key) {
      if (!value.is_primitive() || value.is_null())
        Fail(mark, "a mapping key must be a plain value");
      parent.key = value.is_string() ? value.get<std::string>() : value.dump();
      if (parent.value.contains(parent.key)) Fail(mark, absl::StrCat("duplicate key \"", parent.key, "\""));
      parent.have_key = true;
      return;
    }
    parent.value[parent.key] = std::move(value);
    parent.have_key = false;
  }

  const std::string source_;
  const TextLimits limits_;
  std::vector<Frame> stack_;
  std::map<YAML::anchor_t, std::pair<Json, int64_t>> anchors_;  // finished anchored nodes, their size
  std::set<YAML::anchor_t> open_anchors_;                       // anchored nodes being read
  Json root_;
  int64_t nodes_ = 0;
  int documents_ = 0;
};

}  // namespace

namespace {

template <typename J>
absl::StatusOr<J> ParseJson(std::string_view text, const std::string& source, const TextLimits& limits) {
  RETURN_IF_ERROR(CheckSize(text, source, limits));
  int64_t nodes = 0;
  std::vector<std::set<std::string>> keys;  // per open object, for duplicates
  auto callback = [&](int depth, typename J::parse_event_t event, J& parsed) {
    using E = typename J::parse_event_t;
    if (depth > limits.max_depth)
      throw TextError{absl::StrCat(source, ": nested deeper than ", limits.max_depth, " levels")};
    if (event == E::object_start || event == E::array_start || event == E::value) {
      if (++nodes > limits.max_nodes)
        throw TextError{absl::StrCat(source, ": more than ", limits.max_nodes, " values; the limit is ",
                                     limits.max_nodes)};
    }
    if (event == E::object_start) keys.emplace_back();
    if (event == E::object_end && !keys.empty()) keys.pop_back();
    if (event == E::key && !keys.empty() && !keys.back().insert(parsed.template get<std::string>()).second)
      throw TextError{absl::StrCat(source, ": duplicate key \"", parsed.template get<std::string>(), "\"")};
    return true;
  };
  try {
    return J::parse(text.begin(), text.end(), callback);
  } catch (const TextError& e) {
    return absl::InvalidArgumentError(e.message);
  } catch (const std::exception& e) {
    return absl::InvalidArgumentError(absl::StrCat(source, ": not valid JSON: ", JsonWhat(e)));
  }
}

}  // namespace

absl::StatusOr<Json> ParseJsonText(std::string_view text, const std::string& source, const TextLimits& limits) {
  return ParseJson<Json>(text, source, limits);
}

absl::StatusOr<nlohmann::json> ParseJsonTextSorted(std::string_view text, const std::string& source,
                                                   const TextLimits& limits) {
  return ParseJson<nlohmann::json>(text, source, limits);
}

absl::StatusOr<Json> ParseYamlText(std::string_view text, const std::string& source, const TextLimits& limits) {
  RETURN_IF_ERROR(CheckSize(text, source, limits));
  RETURN_IF_ERROR(CheckUtf8(text, source));
  YamlToJson builder(source, limits);
  try {
    std::istringstream in{std::string(text)};
    YAML::Parser parser(in);
    parser.HandleNextDocument(builder);
    if (parser.HandleNextDocument(builder))
      return absl::InvalidArgumentError(absl::StrCat(source, ": more than one YAML document; a config is one"));
  } catch (const TextError& e) {
    return absl::InvalidArgumentError(e.message);
  } catch (const YAML::Exception& e) {
    return absl::InvalidArgumentError(
        absl::StrCat(source, ": not valid YAML: ", Where(e.mark), ": ", e.msg));
  } catch (const std::exception& e) {
    return absl::InvalidArgumentError(absl::StrCat(source, ": not valid YAML: ", e.what()));
  }
  if (!builder.has_document()) return Json::object();
  return builder.Take();
}

absl::StatusOr<Json> ParseJsonOrYamlText(std::string_view text, const std::string& source, const TextLimits& limits) {
  const size_t first = text.find_first_not_of(" \t\r\n");
  if (first != std::string_view::npos && text[first] == '{') return ParseJsonText(text, source, limits);
  ASSIGN_OR_RETURN(Json j, ParseYamlText(text, source, limits));
  if (j.is_null()) j = Json::object();
  return j;
}

absl::Status CheckUtf8(std::string_view s, std::string_view what) {
  const auto* p = reinterpret_cast<const unsigned char*>(s.data());
  const size_t n = s.size();
  for (size_t i = 0; i < n;) {
    const unsigned c = p[i];
    size_t len = 0;
    uint32_t cp = 0, min = 0;
    if (c < 0x80) {
      ++i;
      continue;
    } else if ((c & 0xE0) == 0xC0) {
      len = 2, cp = c & 0x1F, min = 0x80;
    } else if ((c & 0xF0) == 0xE0) {
      len = 3, cp = c & 0x0F, min = 0x800;
    } else if ((c & 0xF8) == 0xF0) {
      len = 4, cp = c & 0x07, min = 0x10000;
    }
    bool ok = len > 0 && i + len <= n;
    for (size_t k = 1; ok && k < len; ++k) {
      if ((p[i + k] & 0xC0) != 0x80) ok = false;
      cp = (cp << 6) | (p[i + k] & 0x3F);
    }
    ok = ok && cp >= min && cp <= 0x10FFFF && !(cp >= 0xD800 && cp <= 0xDFFF);
    if (!ok)
      return absl::InvalidArgumentError(absl::StrCat(std::string(what), ": not valid UTF-8 (byte 0x", absl::Hex(c, absl::kZeroPad2),
                                                     " at offset ", i, ")"));
    i += len;
  }
  return absl::OkStatus();
}

}  // namespace pb
