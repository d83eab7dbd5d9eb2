#include "tools/cli/args.h"

#include <cmath>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"

namespace pb::cli {

Args& Args::Value(const std::string& name, const std::string& metavar, const std::string& help,
                  const std::string& fallback) {
  order_.push_back(name);
  flags_[name] = Flag{metavar, help, fallback, false};
  return *this;
}

Args& Args::Switch(const std::string& name, const std::string& help) {
  order_.push_back(name);
  flags_[name] = Flag{"", help, "", true};
  return *this;
}

Args& Args::Numbered(const std::string& prefix, int max_n, const std::string& metavar, const std::string& help) {
  order_.push_back(absl::StrCat(prefix, "N"));
  flags_[order_.back()] = Flag{metavar, absl::StrCat(help, " (N = 1..", max_n, ")"), "", false};
  numbered_[prefix] = max_n;
  for (int n = 1; n <= max_n; ++n) flags_[absl::StrCat(prefix, n)] = Flag{metavar, help, "", false};
  return *this;
}

absl::StatusOr<std::map<int, std::string>> Args::GetNumbered(const std::string& prefix) const {
  std::map<int, std::string> values;
  const auto family = numbered_.find(prefix);
  if (family == numbered_.end()) return values;
  for (int n = 1; n <= family->second; ++n)
    if (Has(absl::StrCat(prefix, n))) values[n] = Get(absl::StrCat(prefix, n));
  if (!values.empty())
    for (int n = 1; n < values.rbegin()->first; ++n)
      if (!values.count(n))
        return absl::InvalidArgumentError(absl::StrCat("--", prefix, values.rbegin()->first, " without --", prefix, n,
                                                       ": give one flag per stage, from 1 without a gap"));
  return values;
}

absl::Status Args::Parse(int argc, char** argv, int first) {
  for (int i = first; i < argc; ++i) {
    std::string arg = argv[i];
    if (arg == "--help" || arg == "-h") {
      help_ = true;
      continue;
    }
    if (arg.rfind("--", 0) != 0)
      return absl::InvalidArgumentError(absl::StrCat(command_, ": unexpected argument \"", arg, "\" (see --help)"));
    std::string name = arg.substr(2), value;
    bool inline_value = false;
    if (const size_t eq = name.find('='); eq != std::string::npos) {
      value = name.substr(eq + 1);
      name = name.substr(0, eq);
      inline_value = true;
    }
    const auto it = flags_.find(name);
    const bool placeholder = name.size() > 1 && name.back() == 'N' && numbered_.count(name.substr(0, name.size() - 1));
    if (it == flags_.end() || placeholder)
      return absl::InvalidArgumentError(absl::StrCat(command_, ": unknown flag --", name, " (see --help)"));
    if (it->second.is_switch) {
      if (inline_value) return absl::InvalidArgumentError(absl::StrCat("--", name, " takes no value"));
      given_[name] = "1";
      continue;
    }
    if (!inline_value) {
      if (i + 1 >= argc) return absl::InvalidArgumentError(absl::StrCat("--", name, " needs a value (", it->second.metavar, ")"));
      value = argv[++i];
    }
    given_[name] = value;
  }
  return absl::OkStatus();
}

std::string Args::Get(const std::string& name) const {
  if (const auto it = given_.find(name); it != given_.end()) return it->second;
  const auto f = flags_.find(name);
  return f == flags_.end() ? "" : f->second.fallback;
}

absl::StatusOr<int> Args::GetInt(const std::string& name) const {
  int v = 0;
  if (!absl::SimpleAtoi(Get(name), &v))
    return absl::InvalidArgumentError(absl::StrCat("--", name, ": expected an integer, got \"", Get(name), "\""));
  return v;
}

absl::StatusOr<int> Args::GetInt(const std::string& name, int lo, int hi) const {
  ASSIGN_OR_RETURN(const int value, GetInt(name));
  if (value < lo || value > hi)
    return absl::InvalidArgumentError(absl::StrCat("--", name, ": expected [", lo, ", ", hi, "], got ", value));
  return value;
}

absl::StatusOr<double> Args::GetDouble(const std::string& name) const {
  double v = 0;
  if (!absl::SimpleAtod(Get(name), &v) || !std::isfinite(v))
    return absl::InvalidArgumentError(absl::StrCat("--", name, ": expected a finite number, got \"", Get(name), "\""));
  return v;
}

std::string Args::Usage() const {
  std::string out = absl::StrCat("usage: paintbrush ", command_, " [flags]\n\n", summary_, "\n\nflags:\n");
  for (const std::string& name : order_) {
    const Flag& f = flags_.at(name);  // a Numbered family shows once, as --prefixN
    std::string left = absl::StrCat("  --", name, f.is_switch ? "" : absl::StrCat(" ", f.metavar));
    if (left.size() < 30) left.resize(30, ' ');
    absl::StrAppend(&out, left, " ", f.help, f.fallback.empty() ? "" : absl::StrCat(" (default: ", f.fallback, ")"), "\n");
  }
  absl::StrAppend(&out, "  --help                       show this help\n");
  return out;
}

}  // namespace pb::cli
