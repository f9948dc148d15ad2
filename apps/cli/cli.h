#pragma once
// The command line of every depthmot binary: options declared once and bound to variables whose initial
// values are the defaults, strict value parsing, one error format, generated --help and --version, JSON
// config files and the exit codes.
//
//   TrackOptions o;
//   cli::Parser p("depthmot-track", "[INPUT] --detections DET.txt [options]", "Tracks ...");
//   p.positional("INPUT", o.input, "a video, an image folder or a sequence folder");
//   p.group("tracker");
//   p.choice("--tracker", o.tracker, {"bytetrack", "depthmot", "sort"}, "the tracker");
//   p.option("--track-thresh", o.track_thresh, "T", "high-score threshold").range(0, 1);
//   p.option("--threads", o.threads, "N", "OpenMP threads").range(1, 256).default_text("all cores");
//   return cli::run(argc, argv, p, [&] {
//     if (o.input.empty() && !o.render.empty()) throw cli::UsageError("--render needs the INPUT frames");
//     run_tracking(o);
//     return cli::kExitOk;
//   });
//
// Syntax: `--name value` or `--name=value`; a flag takes no value. The value of `--name value` is the next
// argument unless that starts with "--" (write --name=--x for such a value). "--" ends the options: later
// arguments are positional, as is "-" alone. Repeating an option: the last value wins (a list is replaced,
// not extended). -h / --help, --version and (with allow_config) --config FILE are built in; parsing stops
// at -h / --help / --version before any value is checked.
//
// Values, checked while parsing (before the binary allocates anything):
//   integers  decimal only: an optional '-', digits, within the variable's type (no '+', hex, "1.5", "1e3")
//   numbers   std::from_chars syntax, finite (no '+', hex floats, "nan", "inf"); a value too small for a
//             double is what strtod gives (a subnormal or 0)
//   strings   any text, "" included
//   sizes     WxH, two positive decimal integers
//   choices   one of the declared names
//   lists     comma-separated elements of the above ("" = the empty list)
// The help shows "(default: X)" from the variable's initial value, except for flags, empty strings and
// lists, and values the option itself rejects (a sentinel such as -1 = "the tracker's"); default_text()
// and no_default() override it.
// A bad value throws UsageError "<where>: expected <what>, got <value>", e.g.
//   --threads: expected an integer in [1, 256], got '0'
//   --tracker: expected one of bytetrack, depthmot, sort, got 'x'
//   --input-size: expected WxH with multiples of 32, got '65x33'
//   cfg.json: key 'track-thresh': expected a number in [0, 1], got "x"
// and other mistakes throw "unknown option '--fo' (did you mean '--foo'?)", "--out: expected a value",
// "more than one INPUT given ('a' and 'b')", "missing --out DIR", "--weights: no such file 'x'".
//
// Declaration mistakes (a duplicate name, range() on a string option, ...) throw std::logic_error.
#include <cstddef>
#include <cstdint>
#include <functional>
#include <iostream>
#include <limits>
#include <memory>
#include <optional>
#include <stdexcept>
#include <string>
#include <string_view>
#include <type_traits>
#include <utility>
#include <vector>

namespace depthmot::cli {

/// Exit status of every binary (the last line of every --help says so).
inline constexpr int kExitOk = 0;     // success
inline constexpr int kExitData = 1;   // bad data or a failed run
inline constexpr int kExitUsage = 2;  // usage error: bad option or value

/// A command-line mistake. Thrown by Parser; binaries throw it too for checks across options
/// (`throw cli::UsageError("--weights needs --arch")`). cli::run turns it into exit status 2.
class UsageError : public std::invalid_argument {
 public:
  using std::invalid_argument::invalid_argument;
};

/// An image size given as WxH.
struct Size {
  int64_t w = 0, h = 0;
  bool operator==(const Size&) const = default;
};

/// What must exist at a path given to an option with must_exist().
enum class PathKind { kAny, kFile, kDirectory };

/// What parse() found: run the binary, or print the help / version and exit.
enum class Action { kRun, kHelp, kVersion };

/// "0.1.0 (git 1a2b3c4[-dirty], Release, GNU 12.2.0, -O3 -DNDEBUG -march=native)": the project version,
/// the commit the binary was built from ("unknown" without git; -dirty when tracked files differed from
/// it), the build type, the compiler and the optimisation flags. Generated at build time.
std::string version_string();

namespace detail {

enum class Kind { kFlag, kInt, kDouble, kString, kSize, kChoice };
using Items = std::vector<std::string>;

/// How an option reads and writes its variable: values travel as texts ("items": one for a scalar, the
/// elements for a list), checked by the Option before store() sees them.
struct Binding {
  Kind kind = Kind::kString;
  bool list = false;
  int64_t lo = std::numeric_limits<int64_t>::min(), hi = std::numeric_limits<int64_t>::max();  // type
  std::vector<std::string> choices;
  std::function<void(const Items&)> store;
  std::function<Items()> load;  // the current value; no items for a choice matching none of its values
};

// Conversions of checked texts.
int64_t to_int64(const std::string& text);
double to_double(const std::string& text);
Size to_size(const std::string& text);
std::string format_double(double v);  // shortest text that reads back to the same double

template <class T>
struct IsVector : std::false_type {};
template <class E>
struct IsVector<std::vector<E>> : std::true_type {};

template <class T>
constexpr Kind kind_of() {
  if constexpr (std::is_same_v<T, std::string>) {
    return Kind::kString;
  } else if constexpr (std::is_same_v<T, double>) {
    return Kind::kDouble;
  } else if constexpr (std::is_same_v<T, Size>) {
    return Kind::kSize;
  } else {
    static_assert(std::is_integral_v<T> && !std::is_same_v<T, bool>,
                  "an option is an integer, double, std::string, cli::Size or a std::vector of them; "
                  "a bool is a flag()");
    return Kind::kInt;
  }
}

template <class T>
T from_text(const std::string& s) {
  if constexpr (std::is_same_v<T, std::string>) {
    return s;
  } else if constexpr (std::is_same_v<T, double>) {
    return to_double(s);
  } else if constexpr (std::is_same_v<T, Size>) {
    return to_size(s);
  } else {
    return static_cast<T>(to_int64(s));
  }
}

template <class T>
std::string to_text(const T& v) {
  if constexpr (std::is_same_v<T, std::string>) {
    return v;
  } else if constexpr (std::is_same_v<T, double>) {
    return format_double(v);
  } else if constexpr (std::is_same_v<T, Size>) {
    return std::to_string(v.w) + "x" + std::to_string(v.h);
  } else {
    return std::to_string(v);
  }
}

/// A binding of `kind` whose integers (or size sides) have the limits of integral type T (those of int64_t
/// at most).
template <class T>
Binding limited(Kind kind) {
  Binding b;
  b.kind = kind;
  if constexpr (std::is_integral_v<T>) {
    b.lo = static_cast<int64_t>(std::numeric_limits<T>::min());
    if constexpr (std::in_range<int64_t>(std::numeric_limits<T>::max()))
      b.hi = static_cast<int64_t>(std::numeric_limits<T>::max());
  }
  return b;
}

template <class T>
Binding bind(T& target) {
  if constexpr (IsVector<T>::value) {
    using E = typename T::value_type;
    Binding b = limited<E>(kind_of<E>());
    b.list = true;
    b.store = [&target](const Items& items) {
      target.clear();
      for (const std::string& s : items) target.push_back(from_text<E>(s));
    };
    b.load = [&target] {
      Items items;
      for (const E& x : target) items.push_back(to_text(x));
      return items;
    };
    return b;
  } else {
    Binding b = limited<T>(kind_of<T>());
    b.store = [&target](const Items& items) { target = from_text<T>(items[0]); };
    b.load = [&target] { return Items{to_text(target)}; };
    return b;
  }
}

}  // namespace detail

class Parser;

/// One declared option or positional argument. The modifiers return *this, to be chained after the
/// declaration; each throws std::logic_error when it does not apply to the option's type.
class Option {
 public:
  /// Another spelling, e.g. "-j" for "--threads" (listed first in the help; not a config key).
  Option& alias(std::string name);
  /// Numbers, integers, list elements and size sides: the closed range [lo, hi].
  Option& range(double lo, double hi);
  /// ... at least lo.
  Option& min(double lo);
  /// ... greater than lo (the "> 0" of a frame rate).
  Option& greater_than(double lo);
  /// ... at most hi.
  Option& max(double hi);
  /// Sizes: both sides multiples of n.
  Option& multiple_of(int64_t n);
  /// Strings (and string lists): the path must exist, as a file or a directory when `kind` says so
  /// ("--weights: no such file 'x'"; "" never exists). Relative paths are relative to the working
  /// directory, also in a config file. Checked when the value is set.
  Option& must_exist(PathKind kind = PathKind::kAny);
  /// Strings: `check(text)` throws std::invalid_argument for a malformed value, reported as the usage
  /// error "--frames: <its message>" when the value is set (not called for "").
  Option& validate(std::function<void(const std::string&)> check);
  /// Strings: the path is an output of the run, a file or (kDirectory) a folder it fills; `kind_of`
  /// decides per value instead (a video file or a frame folder). parse() refuses, before any work, an
  /// output that is the same file as an input of the run (an option with must_exist(); hard and symbolic
  /// links included), two outputs on one path, and a folder output inside an input folder or holding an
  /// input ("--out 'a.txt' is also --detections 'a.txt': writing it would destroy an input of this run").
  Option& writes(PathKind kind = PathKind::kFile);
  Option& writes(std::function<PathKind(const std::string&)> kind_of);
  /// An input (must_exist()) that the run's outputs may hold and update, exempt from the checks above:
  /// `--resume DIR` of the run folder that --out names.
  Option& updated_by_outputs();
  /// Lists: `word` stands for the empty list ("--classes all"); to_json() writes it for an empty list.
  Option& empty_as(std::string word);
  /// Positional lists: at most n arguments ("more than 2 FILE given ('c')").
  Option& max_count(size_t n);
  /// parse() throws "missing --out DIR" when the option was given neither on the command line nor in the
  /// config file.
  Option& required();
  /// The help says "(default: text)" instead of the bound variable's initial value.
  Option& default_text(std::string text);
  /// The help says no default.
  Option& no_default();
  /// Runs after each time the value is set (command line or config), e.g. to set a second variable. An
  /// option with an action is written by to_json() only when it was given (as null otherwise), because the
  /// action may mean more than the variable holds.
  Option& on_set(std::function<void()> action);

 private:
  friend class Parser;
  Option(const Parser& parser, bool positional, std::string name, std::string placeholder, std::string help,
         std::string group, detail::Binding binding);

  bool positional() const { return positional_; }
  bool numeric() const;
  std::string spec() const;  // the help's left column: "-j, --threads N"
  std::string key() const;   // the config key: "threads"; a positional's lower case name
  std::string describe(bool low, bool high) const;     // "an integer in [1, 256]"
  std::string interval(bool low, bool high) const;     // " in [1, 256]", " >= 0", ""
  std::pair<int64_t, int64_t> integer_bounds() const;  // the closed integer range a value must be in
  std::optional<detail::Items> value() const;          // the variable's value, if the option would accept it
  std::string default_value() const;
  std::string json() const;
  detail::Items split(const std::string& text) const;  // command-line text -> items
  // Throws UsageError "<where>: expected ..., got <shown>" unless `items` are a valid value; with
  // check_paths also checks must_exist.
  void check(const detail::Items& items, const std::string& where, const std::string& shown,
             bool check_paths) const;
  [[noreturn]] void reject(const std::string& where, const std::string& shown, bool low = false,
                           bool high = false) const;
  void require(bool ok, const char* what) const;

  const Parser& parser_;
  bool positional_;
  std::string name_, placeholder_, help_, group_;
  std::vector<std::string> aliases_;
  detail::Binding binding_;
  double lo_ = -std::numeric_limits<double>::infinity(), hi_ = std::numeric_limits<double>::infinity();
  bool lo_open_ = false;
  int64_t multiple_ = 1;
  std::optional<PathKind> must_exist_;
  std::function<PathKind(const std::string&)> writes_;  // set: an output path (see writes())
  std::function<void(const std::string&)> validate_;
  bool updated_by_outputs_ = false;
  std::string empty_word_;
  size_t max_count_ = std::numeric_limits<size_t>::max();
  bool required_ = false;
  std::optional<std::string> default_text_;
  std::function<void()> on_set_;
  bool given_ = false;
};

/// The options of one binary (or of one subcommand: prog "depthmot-bench layers").
class Parser {
 public:
  /// `usage`: what follows the program name on the usage line; one line per form ("--gt GT --res RES\n
  /// --gt-root DIR --res-root DIR"). `description`: paragraphs after the usage line.
  Parser(std::string prog, std::string usage, std::string description = "");
  Parser(const Parser&) = delete;
  Parser& operator=(const Parser&) = delete;

  /// Options declared from here on are listed under "title:" (before the first group(): "options:").
  /// Groups are listed in the order they were first named.
  void group(std::string title);
  /// Text after the options in the help, before the exit-status line.
  void epilog(std::string text);
  /// Adds --config FILE: a JSON object whose keys are the long option names without "--" (a positional's
  /// key is its name in lower case) and whose values are what the command line would give: a number or a
  /// string for a scalar (as its text: "1.5", "576x320", "depthmot"), true / false for a flag (false leaves
  /// the variable as it is), an array or a comma-separated string for a list, null for "not given". The
  /// values are checked as on the command line; the command line overrides the file wherever --config
  /// stands. Errors name the file: "cfg.json:3:5: <JSON syntax error>", "cfg.json: unknown key 'foo'",
  /// "cfg.json: key 'threads': expected an integer in [1, 256], got 0".
  void allow_config();

  /// A flag: `--name` sets target = value (bool flags: true). Several flags may share a variable
  /// (--letterbox = 1, --plain-resize = 0). The help shows no default unless default_text() gives one.
  template <class T>
  Option& flag(std::string name, T& target, std::type_identity_t<T> value, std::string help) {
    detail::Binding b;
    b.kind = detail::Kind::kFlag;
    b.store = [&target, value](const detail::Items& items) {
      if (items[0] == "true") target = value;
    };
    b.load = [&target, value] { return detail::Items{target == value ? "true" : "false"}; };
    return add(std::move(name), "", std::move(help), std::move(b));
  }
  Option& flag(std::string name, bool& target, std::string help) {
    return flag(std::move(name), target, true, std::move(help));
  }

  /// An option with a value: target is an integer type (int, int64_t, ...; unsigned ones up to INT64_MAX),
  /// double, std::string, cli::Size, or a std::vector of one of them (a comma-separated list). `name` is
  /// "--long-name"; `placeholder` names the value in the help ("N", "FILE", "WxH", "LIST").
  template <class T>
  Option& option(std::string name, T& target, std::string placeholder, std::string help) {
    return add(std::move(name), std::move(placeholder), std::move(help), detail::bind(target));
  }

  /// A WxH size into two integer variables.
  template <class T>
  requires std::is_integral_v<T> Option& size(std::string name, T& width, T& height, std::string placeholder,
                                              std::string help) {
    detail::Binding b = detail::limited<T>(detail::Kind::kSize);
    b.store = [&width, &height](const detail::Items& items) {
      const Size s = detail::to_size(items[0]);
      width = static_cast<T>(s.w);
      height = static_cast<T>(s.h);
    };
    b.load = [&width, &height] {
      return detail::Items{detail::to_text(Size{int64_t(width), int64_t(height)})};
    };
    return add(std::move(name), std::move(placeholder), std::move(help), std::move(b));
  }

  /// One of named values, e.g. {{"bytetrack", Tracker::kByteTrack}, ...}: the help shows
  /// "--tracker {bytetrack,depthmot,sort}" and the default is the name of the target's initial value
  /// (none when it matches no choice).
  template <class T>
  requires(!std::is_same_v<T, std::string>) Option& choice(std::string name, T& target,
                                                           std::vector<std::pair<std::string, T>> choices,
                                                           std::string help) {
    detail::Binding b;
    b.kind = detail::Kind::kChoice;
    for (const auto& c : choices) b.choices.push_back(c.first);
    b.store = [&target, choices](const detail::Items& items) {
      for (const auto& [n, v] : choices)
        if (n == items[0]) target = v;
    };
    b.load = [&target, choices]() -> detail::Items {
      for (const auto& [n, v] : choices)
        if (v == target) return {n};
      return {};
    };
    return add(std::move(name), "", std::move(help), std::move(b));
  }
  /// A choice stored as its name.
  Option& choice(std::string name, std::string& target, std::vector<std::string> names, std::string help);

  /// A positional argument, filled in declaration order; optional unless required(). A std::vector target
  /// takes every remaining argument (see max_count()) and must be the last positional.
  template <class T>
  Option& positional(std::string name, T& target, std::string help) {
    return add(std::move(name), "", std::move(help), detail::bind(target), true);
  }

  /// Parses the arguments after the program name into the bound variables: the config file first, then
  /// the command line in order. Returns kHelp / kVersion as soon as -h / --help / --version is met. Throws
  /// UsageError. Call once.
  Action parse(const std::vector<std::string>& args);
  /// True when the option (long name, alias or positional name) was set by the command line or the config.
  bool given(std::string_view name) const;
  /// The --help text: usage, description, the options by group with defaults (wrapped at 100 columns),
  /// the epilog, and the exit-status line.
  std::string help() const;
  /// Every option's resolved value as a JSON object in declaration order, which --config reads back to
  /// the same variables: null for a value the option would not accept itself (a sentinel default such as
  /// -1 = "the tracker's"), for a choice matching no name, and for an option with an on_set() action that
  /// was not given. Built-in options are not written.
  std::string to_json() const;
  const std::string& prog() const { return prog_; }

 private:
  friend class Option;
  Option& add(std::string name, std::string placeholder, std::string help, detail::Binding binding,
              bool positional = false);
  Option* find(std::string_view name) const;
  static bool builtin(std::string_view name);
  void set(Option& o, const detail::Items& items, const std::string& where, const std::string& shown);
  void check_outputs() const;  // paths.cpp
  void apply_config(const std::string& path);
  size_t help_column() const;

  std::string prog_, usage_, description_, epilog_, group_;
  std::vector<std::string> groups_;
  std::vector<std::unique_ptr<Option>> options_;  // declaration order; unique_ptr keeps references valid
  bool config_ = false;
};

/// The main of a binary: parses `args` (those after the program name); --help prints help() to `out`,
/// --version "<prog> <version_string()>"; both exit 0. Then runs body and returns what it returns.
/// Errors go to `err` as "<prog>: <message>" (no second prefix when the message has one) and give the
/// exit status: UsageError (from parsing or body) 2, with the line "Try '<prog> --help'."; std::bad_alloc
/// "out of memory" 1; any other exception 1.
int run(const std::vector<std::string>& args, Parser& parser, const std::function<int()>& body,
        std::ostream& out = std::cout, std::ostream& err = std::cerr);
int run(int argc, char** argv, Parser& parser, const std::function<int()>& body);

/// A subcommand: `prog name [options]`. run gets the arguments after the name; it builds its own Parser
/// (prog "depthmot-bench layers") and calls cli::run with the streams it is given.
struct Command {
  std::string name, summary;
  std::function<int(const std::vector<std::string>& args, std::ostream& out, std::ostream& err)> run;
};

/// The main of a binary with subcommands: runs the command named by args[0]. --help / -h / help list the
/// commands (with `description` and their summaries), --version prints the version; a missing or unknown
/// command is a usage error (exit 2).
int run_commands(const std::vector<std::string>& args, const std::string& prog,
                 const std::string& description, const std::vector<Command>& commands,
                 std::ostream& out = std::cout, std::ostream& err = std::cerr);
int run_commands(int argc, char** argv, const std::string& prog, const std::string& description,
                 const std::vector<Command>& commands);

}  // namespace depthmot::cli
