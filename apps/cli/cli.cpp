#include "apps/cli/cli.h"

#include <algorithm>
#include <cctype>
#include <charconv>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>

#include "apps/cli/text.h"
#include "core/io/json.h"

namespace depthmot::cli {

using core::io::json_quote;
using core::io::JsonValue;
using detail::did_you_mean;
using detail::in_quotes;
using detail::Items;
using detail::join;
using detail::Kind;
using detail::split_on;

namespace {

// A parsed JSON value written back as compact JSON, to quote it in messages.
std::string json_text(const JsonValue& v) {
  std::vector<std::string> parts;
  switch (v.kind) {
    case JsonValue::Kind::Null:
      return "null";
    case JsonValue::Kind::Bool:
      return v.boolean ? "true" : "false";
    case JsonValue::Kind::Number:
      return v.text;
    case JsonValue::Kind::String:
      return json_quote(v.text);
    case JsonValue::Kind::Array:
      for (const JsonValue& item : v.items) parts.push_back(json_text(item));
      return "[" + join(parts, ", ") + "]";
    case JsonValue::Kind::Object:
      for (const auto& [key, item] : v.members) parts.push_back(json_quote(key) + ": " + json_text(item));
      return "{" + join(parts, ", ") + "}";
  }
  return "";
}

std::optional<int64_t> parse_integer(std::string_view s) {
  int64_t v = 0;
  const auto [end, ec] = std::from_chars(s.data(), s.data() + s.size(), v, 10);
  if (s.empty() || ec != std::errc() || end != s.data() + s.size()) return std::nullopt;
  return v;
}

std::optional<double> parse_number(const std::string& s) {
  double v = 0;
  const auto [end, ec] = std::from_chars(s.data(), s.data() + s.size(), v);
  if (s.empty() || end != s.data() + s.size()) return std::nullopt;
  // from_chars reports a value below the smallest subnormal as out of range; strtod rounds it (to 0 or a
  // subnormal) and overflows to infinity, which the finiteness test rejects.
  if (ec == std::errc::result_out_of_range)
    v = std::strtod(s.c_str(), nullptr);
  else if (ec != std::errc())
    return std::nullopt;
  if (!std::isfinite(v)) return std::nullopt;
  return v;
}

std::optional<Size> parse_size(std::string_view s) {
  const size_t x = s.find('x');
  if (x == std::string_view::npos) return std::nullopt;
  const auto w = parse_integer(s.substr(0, x)), h = parse_integer(s.substr(x + 1));
  // Digits only: "-8x8" and "8x-8" are not sizes.
  if (!w || !h || s[0] == '-' || s[x + 1] == '-') return std::nullopt;
  return Size{*w, *h};
}

}  // namespace

namespace detail {

int64_t to_int64(const std::string& text) {
  return *parse_integer(text);
}

double to_double(const std::string& text) {
  return *parse_number(text);
}

Size to_size(const std::string& text) {
  return *parse_size(text);
}

std::string format_double(double v) {
  char buf[32];
  return std::string(buf, std::to_chars(buf, buf + sizeof buf, v).ptr);
}

}  // namespace detail

// ---- Option ----

Option::Option(const Parser& parser, bool positional, std::string name, std::string placeholder,
               std::string help, std::string group, detail::Binding binding)
    : parser_(parser),
      positional_(positional),
      name_(std::move(name)),
      placeholder_(std::move(placeholder)),
      help_(std::move(help)),
      group_(std::move(group)),
      binding_(std::move(binding)) {
  if (binding_.kind == Kind::kChoice) placeholder_ = "{" + join(binding_.choices, ",") + "}";
}

void Option::require(bool ok, const char* what) const {
  if (!ok) throw std::logic_error(name_ + ": " + what);
}

bool Option::numeric() const {
  return binding_.kind == Kind::kInt || binding_.kind == Kind::kDouble || binding_.kind == Kind::kSize;
}

Option& Option::alias(std::string name) {
  require(!positional() && name.size() > 1 && name[0] == '-', "an alias is -x or --x of an option");
  require(!parser_.find(name) && !Parser::builtin(name), "alias of another option");
  aliases_.push_back(std::move(name));
  return *this;
}

Option& Option::range(double lo, double hi) {
  require(lo <= hi, "range() needs lo <= hi");
  return min(lo).max(hi);
}

Option& Option::min(double lo) {
  require(numeric(), "a bound needs a numeric option");
  lo_ = lo, lo_open_ = false;
  return *this;
}

Option& Option::greater_than(double lo) {
  min(lo);
  lo_open_ = true;
  return *this;
}

Option& Option::max(double hi) {
  require(numeric(), "a bound needs a numeric option");
  hi_ = hi;
  return *this;
}

Option& Option::multiple_of(int64_t n) {
  require(binding_.kind == Kind::kSize && n >= 1, "multiple_of() needs a size option and n >= 1");
  multiple_ = n;
  return *this;
}

Option& Option::writes(PathKind kind) {
  return writes([kind](const std::string&) { return kind; });
}

Option& Option::writes(std::function<PathKind(const std::string&)> kind_of) {
  require(binding_.kind == Kind::kString, "writes() needs a string option");
  writes_ = std::move(kind_of);
  return *this;
}

Option& Option::updated_by_outputs() {
  require(binding_.kind == Kind::kString, "updated_by_outputs() needs a string option");
  updated_by_outputs_ = true;
  return *this;
}

Option& Option::must_exist(PathKind kind) {
  require(binding_.kind == Kind::kString, "must_exist() needs a string option");
  must_exist_ = kind;
  return *this;
}

Option& Option::validate(std::function<void(const std::string&)> check) {
  require(binding_.kind == Kind::kString, "validate() needs a string option");
  validate_ = std::move(check);
  return *this;
}

Option& Option::empty_as(std::string word) {
  require(binding_.list && !positional(), "empty_as() needs a list option");
  empty_word_ = std::move(word);
  return *this;
}

Option& Option::max_count(size_t n) {
  require(binding_.list && positional(), "max_count() needs a positional list");
  max_count_ = n;
  return *this;
}

Option& Option::required() {
  required_ = true;
  return *this;
}

Option& Option::default_text(std::string text) {
  default_text_ = std::move(text);
  return *this;
}

Option& Option::no_default() {
  return default_text("");
}

Option& Option::on_set(std::function<void()> action) {
  on_set_ = std::move(action);
  return *this;
}

std::string Option::spec() const {
  std::string s;
  for (const std::string& a : aliases_) s += a + ", ";
  s += name_;
  if (positional() && binding_.list) s += "...";
  if (!placeholder_.empty()) s += " " + placeholder_;
  return s;
}

std::string Option::key() const {
  if (!positional()) return name_.substr(name_.find_first_not_of('-'));
  std::string k = name_;
  for (char& c : k) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return k;
}

std::pair<int64_t, int64_t> Option::integer_bounds() const {
  auto clamp = [&](double b) {
    if (b <= static_cast<double>(binding_.lo)) return binding_.lo;
    if (b >= static_cast<double>(binding_.hi)) return binding_.hi;
    return static_cast<int64_t>(b);
  };
  return {clamp(lo_open_ ? std::floor(lo_) + 1 : std::ceil(lo_)), clamp(std::floor(hi_))};
}

// The declared bounds (and, where `low` / `high` say a value fell outside them, the variable's type limits)
// as " in [lo, hi]", " >= lo", " > lo", " <= hi" or "".
std::string Option::interval(bool low, bool high) const {
  std::string lo, hi;
  if (binding_.kind != Kind::kDouble) {
    const auto [l, h] = integer_bounds();
    if (std::isfinite(lo_) || low) lo = std::to_string(l);
    if (std::isfinite(hi_) || high) hi = std::to_string(h);
    if (!lo.empty() && !hi.empty()) return " in [" + lo + ", " + hi + "]";
    if (!lo.empty()) return " >= " + lo;
  } else {
    if (std::isfinite(lo_)) lo = detail::format_double(lo_);
    if (std::isfinite(hi_)) hi = detail::format_double(hi_);
    if (!lo.empty() && !hi.empty()) return " in " + std::string(lo_open_ ? "(" : "[") + lo + ", " + hi + "]";
    if (!lo.empty()) return (lo_open_ ? " > " : " >= ") + lo;
  }
  return hi.empty() ? "" : " <= " + hi;
}

std::string Option::describe(bool low, bool high) const {
  const std::string bounds = interval(low, high);
  std::string size = "WxH";
  if (multiple_ > 1) size += " with multiples of " + std::to_string(multiple_);
  if (!bounds.empty()) size += (multiple_ > 1 ? "" : " with sides") + bounds;
  switch (binding_.kind) {
    case Kind::kFlag:
      return "true or false";
    case Kind::kInt:
      return binding_.list ? "a comma-separated list of integers" + bounds : "an integer" + bounds;
    case Kind::kDouble:
      return binding_.list ? "a comma-separated list of numbers" + bounds : "a number" + bounds;
    case Kind::kString:
      return binding_.list ? "a comma-separated list of strings" : "a string";
    case Kind::kSize:
      return binding_.list ? "a comma-separated list of sizes " + size : size;
    case Kind::kChoice:
      return "one of " + join(binding_.choices, ", ");
  }
  return "";
}

Items Option::split(const std::string& text) const {
  if (!binding_.list) return {text};
  Items items;
  if (text.empty() || text == empty_word_) return items;
  for (const std::string_view element : split_on(text, ',')) items.emplace_back(element);
  return items;
}

void Option::reject(const std::string& where, const std::string& shown, bool low, bool high) const {
  throw UsageError(where + ": expected " + describe(low, high) + ", got " + shown);
}

void Option::check(const Items& items, const std::string& where, const std::string& shown,
                   bool check_paths) const {
  auto fail = [&] { reject(where, shown); };
  const auto [lo, hi] = integer_bounds();
  auto check_integer = [&](int64_t v) {
    const bool low = v<lo, high = v> hi;
    if (low || high) reject(where, shown, low, high);
  };
  if (!binding_.list && items.size() != 1) fail();
  for (const std::string& item : items) {
    switch (binding_.kind) {
      case Kind::kFlag:
        if (item != "true" && item != "false") fail();
        break;
      case Kind::kInt: {
        const auto v = parse_integer(item);
        if (!v) fail();
        check_integer(*v);
        break;
      }
      case Kind::kDouble: {
        const auto v = parse_number(item);
        if (!v || *v < lo_ || (lo_open_ && *v == lo_) || *v > hi_) fail();
        break;
      }
      case Kind::kSize: {
        const auto s = parse_size(item);
        if (!s || s->w < 1 || s->h < 1 || s->w % multiple_ || s->h % multiple_) fail();
        check_integer(s->w);
        check_integer(s->h);
        break;
      }
      case Kind::kChoice:
        if (std::find(binding_.choices.begin(), binding_.choices.end(), item) == binding_.choices.end())
          fail();
        break;
      case Kind::kString: {
        if (validate_ && !item.empty()) try {
            validate_(item);
          } catch (const std::invalid_argument& e) {
            throw UsageError(where + ": " + e.what());
          }
        // "" never exists, also without check_paths: to_json() writes an unset path as null.
        if (!must_exist_ || (!check_paths && !item.empty())) break;
        namespace fs = std::filesystem;
        std::error_code ec;
        const fs::file_status st = fs::status(item, ec);
        if (*must_exist_ == PathKind::kFile && fs::is_directory(st))
          throw UsageError(where + ": " + in_quotes(item) + " is a directory, expected a file");
        if (*must_exist_ == PathKind::kFile && !fs::is_regular_file(st))
          throw UsageError(where + ": no such file " + in_quotes(item));
        if (*must_exist_ == PathKind::kDirectory && fs::is_regular_file(st))
          throw UsageError(where + ": " + in_quotes(item) + " is a file, expected a directory");
        if (*must_exist_ == PathKind::kDirectory && !fs::is_directory(st))
          throw UsageError(where + ": no such directory " + in_quotes(item));
        if (!fs::exists(st)) throw UsageError(where + ": no such file or directory " + in_quotes(item));
        break;
      }
    }
  }
}

std::optional<Items> Option::value() const {
  Items items = binding_.load();
  try {
    check(items, name_, "", false);
  } catch (const UsageError&) {
    return std::nullopt;  // a sentinel such as -1 = "the tracker's", or a choice matching no name
  }
  return items;
}

std::string Option::default_value() const {
  if (default_text_) return *default_text_;
  const std::optional<Items> items = value();
  if (binding_.kind == Kind::kFlag || !items) return "";
  return binding_.list && items->empty() ? empty_word_ : join(*items, ",");
}

std::string Option::json() const {
  const std::optional<Items> items = value();
  if ((on_set_ && !given_) || !items) return "null";
  if (binding_.list && items->empty() && !empty_word_.empty()) return json_quote(empty_word_);
  const bool bare =
      binding_.kind == Kind::kFlag || binding_.kind == Kind::kInt || binding_.kind == Kind::kDouble;
  std::vector<std::string> values;
  for (const std::string& item : *items) values.push_back(bare ? item : json_quote(item));
  return binding_.list ? "[" + join(values, ", ") + "]" : values[0];
}

// ---- Parser ----

Parser::Parser(std::string prog, std::string usage, std::string description)
    : prog_(std::move(prog)), usage_(std::move(usage)), description_(std::move(description)) {}

void Parser::group(std::string title) {
  if (std::find(groups_.begin(), groups_.end(), title) == groups_.end()) groups_.push_back(title);
  group_ = std::move(title);
}

void Parser::epilog(std::string text) {
  epilog_ = std::move(text);
}

void Parser::allow_config() {
  config_ = true;
}

Option& Parser::choice(std::string name, std::string& target, std::vector<std::string> names,
                       std::string help) {
  detail::Binding b;
  b.kind = Kind::kChoice;
  b.choices = std::move(names);
  b.store = [&target](const Items& items) { target = items[0]; };
  b.load = [&target, choices = b.choices]() -> Items {
    if (std::find(choices.begin(), choices.end(), target) == choices.end()) return {};
    return {target};
  };
  return add(std::move(name), "", std::move(help), std::move(b));
}

Option& Parser::add(std::string name, std::string placeholder, std::string help, detail::Binding binding,
                    bool positional) {
  auto o = std::unique_ptr<Option>(new Option(*this, positional, std::move(name), std::move(placeholder),
                                              std::move(help), group_, std::move(binding)));
  o->require(positional ? !o->name_.empty() && o->name_[0] != '-'
                        : o->name_.size() > 2 && o->name_.rfind("--", 0) == 0,
             "an option is named --long-name, a positional NAME");
  o->require(!find(o->name_) && !builtin(o->name_), "declared twice or built in");
  for (const auto& other : options_) {
    o->require(other->key() != o->key(), "has the config key of another option");
    o->require(!positional || !other->positional() || !other->binding_.list,
               "a positional after a positional list");
  }
  options_.push_back(std::move(o));
  return *options_.back();
}

bool Parser::builtin(std::string_view name) {
  return name == "-h" || name == "--help" || name == "--version" || name == "--config";
}

Option* Parser::find(std::string_view name) const {
  for (const auto& o : options_) {
    if (o->name_ == name) return o.get();
    for (const std::string& a : o->aliases_)
      if (a == name) return o.get();
  }
  return nullptr;
}

bool Parser::given(std::string_view name) const {
  const Option* o = find(name);
  if (!o) throw std::logic_error("given(): no option " + std::string(name));
  return o->given_;
}

void Parser::set(Option& o, const Items& items, const std::string& where, const std::string& shown) {
  o.check(items, where, shown, true);
  o.binding_.store(items);
  o.given_ = true;
  if (o.on_set_) o.on_set_();
}

void Parser::apply_config(const std::string& path) {
  std::error_code ec;
  std::ifstream in(path, std::ios::binary);
  if (!std::filesystem::is_regular_file(path, ec) || !in)
    throw UsageError("--config: no such file " + in_quotes(path));
  const std::string text{std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
  JsonValue doc;
  try {
    doc = core::io::parse_json(text);
  } catch (const core::io::JsonError& e) {
    const auto [line, column] = core::io::json_line_column(text, e.offset());
    throw UsageError(path + ":" + std::to_string(line) + ":" + std::to_string(column) + ": " + e.what());
  }
  if (doc.kind != JsonValue::Kind::Object)
    throw UsageError(path + ": expected a JSON object, got " + core::io::json_kind_name(doc.kind));
  std::vector<std::string> keys;
  for (const auto& o : options_) keys.push_back(o->key());
  for (const auto& [key, value] : doc.members) {
    const auto k = std::find(keys.begin(), keys.end(), key);
    if (k == keys.end()) throw UsageError(path + ": unknown key " + in_quotes(key) + did_you_mean(key, keys));
    Option& o = *options_[size_t(k - keys.begin())];
    if (value.kind == JsonValue::Kind::Null) continue;
    const std::string where = path + ": key " + in_quotes(key), shown = json_text(value);
    const bool scalar = value.kind == JsonValue::Kind::Number || value.kind == JsonValue::Kind::String;
    Items items;
    if (o.binding_.kind == Kind::kFlag) {
      if (value.kind != JsonValue::Kind::Bool) o.reject(where, shown);
      if (!value.boolean) continue;  // the flag not given
      items = {"true"};
    } else if (scalar) {
      items = o.positional() ? Items{value.text} : o.split(value.text);
    } else if (value.kind == JsonValue::Kind::Array && o.binding_.list) {
      for (const JsonValue& item : value.items) {
        if (item.kind != JsonValue::Kind::Number && item.kind != JsonValue::Kind::String)
          o.reject(where, shown);
        items.push_back(item.text);
      }
    } else {
      o.reject(where, shown);
    }
    set(o, items, where, shown);
  }
}

Action Parser::parse(const std::vector<std::string>& args) {
  struct Assignment {
    Option* option;
    Items items;
    std::string shown;
  };
  std::vector<Assignment> assignments;
  std::optional<std::string> config;
  std::vector<Option*> positionals;
  for (const auto& o : options_)
    if (o->positional()) positionals.push_back(o.get());
  size_t next = 0;                // the positional the next positional argument fills
  std::optional<size_t> list_at;  // the assignment of a positional list
  auto add_positional = [&](const std::string& arg) {
    if (next == positionals.size()) {
      if (positionals.empty()) throw UsageError("unexpected argument " + in_quotes(arg));
      const auto last = std::find_if(assignments.rbegin(), assignments.rend(),
                                     [&](const Assignment& a) { return a.option == positionals.back(); });
      throw UsageError("more than one " + last->option->name_ + " given (" + last->shown + " and " +
                       in_quotes(arg) + ")");
    }
    Option* p = positionals[next];
    if (!p->binding_.list) {
      assignments.push_back({p, {arg}, in_quotes(arg)});
      ++next;
      return;
    }
    if (!list_at) list_at = assignments.size(), assignments.push_back({p, {}, ""});
    Assignment& list = assignments[*list_at];
    if (list.items.size() == p->max_count_)
      throw UsageError("more than " + std::to_string(p->max_count_) + " " + p->name_ + " given (" +
                       in_quotes(arg) + ")");
    list.items.push_back(arg);
    list.shown = in_quotes(join(list.items, " "));
  };

  bool options_done = false;
  for (size_t i = 0; i < args.size(); ++i) {
    const std::string& arg = args[i];
    if (!options_done && arg == "--") {
      options_done = true;
      continue;
    }
    if (options_done || arg.size() < 2 || arg[0] != '-') {
      add_positional(arg);
      continue;
    }
    const size_t eq = arg.rfind("--", 0) == 0 ? arg.find('=') : std::string::npos;
    const std::string name = arg.substr(0, eq);
    std::optional<std::string> inline_value;
    if (eq != std::string::npos) inline_value = arg.substr(eq + 1);
    if (name == "--help" || name == "-h") return Action::kHelp;
    if (name == "--version") return Action::kVersion;
    auto value = [&]() -> std::string {
      if (inline_value) return *inline_value;
      if (i + 1 == args.size() || args[i + 1].rfind("--", 0) == 0)
        throw UsageError(name + ": expected a value");
      return args[++i];
    };
    if (config_ && name == "--config") {
      config = value();
      continue;
    }
    Option* o = find(name);
    if (!o) {
      std::vector<std::string> names = {"--help", "--version"};
      if (config_) names.push_back("--config");
      for (const auto& other : options_)
        if (!other->positional()) {
          names.push_back(other->name_);
          names.insert(names.end(), other->aliases_.begin(), other->aliases_.end());
        }
      throw UsageError("unknown option " + in_quotes(name) + did_you_mean(name, names));
    }
    if (o->binding_.kind == Kind::kFlag) {
      if (inline_value) throw UsageError(o->name_ + ": expected no value, got " + in_quotes(*inline_value));
      assignments.push_back({o, {"true"}, ""});
    } else {
      const std::string v = value();
      assignments.push_back({o, o->split(v), in_quotes(v)});
    }
  }

  if (config) apply_config(*config);
  for (const Assignment& a : assignments) set(*a.option, a.items, a.option->name_, a.shown);
  for (const auto& o : options_)
    if (o->required_ && !o->given_) throw UsageError("missing " + o->spec());
  check_outputs();
  return Action::kRun;
}

std::string Parser::to_json() const {
  std::string s = "{";
  for (size_t i = 0; i < options_.size(); ++i)
    s += (i ? ",\n  " : "\n  ") + json_quote(options_[i]->key()) + ": " + options_[i]->json();
  return s + (options_.empty() ? "}\n" : "\n}\n");
}

}  // namespace depthmot::cli
