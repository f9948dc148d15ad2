// The help texts and the main wrappers of the cli layer (apps/cli/cli.h).
#include <algorithm>
#include <new>

#include "apps/cli/cli.h"
#include "apps/cli/text.h"

namespace depthmot::cli {

using detail::did_you_mean;
using detail::in_quotes;
using detail::join;
using detail::split_on;

namespace {

constexpr size_t kWidth = 100;   // help lines wrap here
constexpr size_t kMaxSpec = 26;  // a longer option spec puts its help text on the next line
constexpr const char* kExitStatus =
    "Exit status: 0 success, 1 bad data or a failed run, 2 usage error (bad option or value).\n";

// The built-in options as the help lists them.
constexpr std::pair<const char*, const char*> kConfigEntry = {
    "--config FILE",
    "read options from a JSON object {\"option-name\": value, ...}; the command line overrides it"};
constexpr std::pair<const char*, const char*> kBuiltinEntries[] = {
    {"-h, --help", "print this help and exit"},
    {"--version", "print the version and build of this binary and exit"}};

// Appends `text` to `out`, whose last line holds `column` characters, breaking lines at spaces before
// kWidth. Lines after a newline in `text` and continuation lines start at `indent` plus the leading spaces
// of their line of `text`.
void append_wrapped(std::string& out, std::string_view text, size_t indent, size_t column) {
  bool first_line = true;
  for (const std::string_view line : split_on(text, '\n')) {
    if (!first_line) {
      out += '\n';
      out.append(indent, ' ');
      column = indent;
    }
    first_line = false;
    const size_t lead = std::min(line.find_first_not_of(' '), line.size());
    out.append(lead, ' ');
    column += lead;
    bool line_start = true;
    for (const std::string_view word : split_on(line.substr(lead), ' ')) {
      if (word.empty()) continue;
      if (!line_start && column + 1 + word.size() > kWidth) {
        out += '\n';
        out.append(indent + lead, ' ');
        column = indent + lead;
        line_start = true;
      }
      if (!line_start) out += ' ', ++column;
      out += word;
      column += word.size();
      line_start = false;
    }
  }
}

// A blank line and the wrapped paragraphs, unless `text` is empty.
void append_paragraphs(std::string& out, std::string_view text) {
  if (text.empty()) return;
  out += '\n';
  append_wrapped(out, text, 0, 0);
  out += '\n';
}

// One help entry: "  spec" and its text from `column` on (on the next line for a long spec).
void append_entry(std::string& out, const std::string& spec, const std::string& text, size_t column) {
  out += "  " + spec;
  if (!text.empty()) {
    if (2 + spec.size() + 2 > column) {
      out += '\n';
      out.append(column, ' ');
    } else {
      out.append(column - 2 - spec.size(), ' ');
    }
    append_wrapped(out, text, column, column);
  }
  out += '\n';
}

std::string with_prefix(const std::string& prog, const std::string& message) {
  return message.rfind(prog + ": ", 0) == 0 ? message : prog + ": " + message;
}

// Runs f and turns its exceptions into the message on `err` and the exit status.
int guarded(const std::string& prog, std::ostream& err, const std::function<int()>& f) {
  try {
    return f();
  } catch (const UsageError& e) {
    err << with_prefix(prog, e.what()) << "\nTry '" << prog << " --help'.\n";
    return kExitUsage;
  } catch (const std::bad_alloc&) {
    err << prog << ": out of memory\n";
    return kExitData;
  } catch (const std::exception& e) {
    err << with_prefix(prog, e.what()) << '\n';
    return kExitData;
  } catch (...) {
    err << prog << ": unknown error\n";
    return kExitData;
  }
}

}  // namespace

size_t Parser::help_column() const {
  size_t widest = config_ ? std::string_view(kConfigEntry.first).size() : 0;
  for (const auto& [spec, text] : kBuiltinEntries) widest = std::max(widest, std::string_view(spec).size());
  for (const auto& o : options_) {
    const size_t n = o->spec().size();
    if (n <= kMaxSpec) widest = std::max(widest, n);
  }
  return 2 + widest + 2;
}

std::string Parser::help() const {
  std::string s;
  for (const std::string_view form : split_on(usage_, '\n')) {  // one line per form
    s.append(s.empty() ? "usage: " : "       ").append(prog_);
    if (!form.empty()) s.append(" ").append(form);
    s += '\n';
  }
  append_paragraphs(s, description_);
  const size_t column = help_column();
  auto section = [&](const std::string& title, bool positional, const std::string& group) {
    std::string entries;
    for (const auto& o : options_) {
      if (o->positional() != positional || (!positional && o->group_ != group)) continue;
      std::string text = o->help_;
      if (const std::string d = o->default_value(); !d.empty())
        text.append(text.empty() ? "" : " ").append("(default: ").append(d).append(")");
      append_entry(entries, o->spec(), text, column);
    }
    if (!entries.empty()) s += "\n" + title + ":\n" + entries;
  };
  section("arguments", true, "");
  section("options", false, "");
  for (const std::string& g : groups_) section(g, false, g);
  s += "\ngeneral:\n";
  if (config_) append_entry(s, kConfigEntry.first, kConfigEntry.second, column);
  for (const auto& [spec, text] : kBuiltinEntries) append_entry(s, spec, text, column);
  append_paragraphs(s, epilog_);
  return s + "\n" + kExitStatus;
}

int run(const std::vector<std::string>& args, Parser& parser, const std::function<int()>& body,
        std::ostream& out, std::ostream& err) {
  return guarded(parser.prog(), err, [&] {
    switch (parser.parse(args)) {
      case Action::kHelp:
        out << parser.help();
        return kExitOk;
      case Action::kVersion:
        out << parser.prog() << ' ' << version_string() << '\n';
        return kExitOk;
      case Action::kRun:
        break;
    }
    return body();
  });
}

int run(int argc, char** argv, Parser& parser, const std::function<int()>& body) {
  return run(std::vector<std::string>(argv + 1, argv + argc), parser, body);
}

int run_commands(const std::vector<std::string>& args, const std::string& prog,
                 const std::string& description, const std::vector<Command>& commands, std::ostream& out,
                 std::ostream& err) {
  std::vector<std::string> names;
  for (const Command& c : commands) names.push_back(c.name);
  return guarded(prog, err, [&] {
    if (args.empty()) throw UsageError("expected a command (" + join(names, ", ") + ")");
    const std::string& name = args[0];
    if (name == "--help" || name == "-h" || name == "help") {
      std::string s = "usage: " + prog + " <command> [options]\n";
      append_paragraphs(s, description);
      size_t widest = 0;
      for (const std::string& n : names) widest = std::max(widest, n.size());
      s += "\ncommands:\n";
      for (const Command& c : commands)
        append_entry(s, c.name, c.summary, 2 + std::min(widest, kMaxSpec) + 2);
      out << s << "\n'" << prog << " <command> --help' describes a command's options.\n\n" << kExitStatus;
      return kExitOk;
    }
    if (name == "--version") {
      out << prog << ' ' << version_string() << '\n';
      return kExitOk;
    }
    for (const Command& c : commands)
      if (c.name == name) return c.run(std::vector<std::string>(args.begin() + 1, args.end()), out, err);
    throw UsageError("unknown command " + in_quotes(name) + did_you_mean(name, names));
  });
}

int run_commands(int argc, char** argv, const std::string& prog, const std::string& description,
                 const std::vector<Command>& commands) {
  return run_commands(std::vector<std::string>(argv + 1, argv + argc), prog, description, commands);
}

}  // namespace depthmot::cli
