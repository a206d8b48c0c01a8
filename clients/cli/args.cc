// The only translation unit that includes CLI11.
#include "args.h"

#include <CLI/CLI.hpp>

#include <cstdio>
#include <cstdlib>
#include <deque>
#include <utility>

namespace deltamap::cli {

namespace {

struct Help {
  const char* def;  // shown as the default; "" = none
  const char* text;
};

// Option help, by "command option" first (defaults that differ between
// commands), then by option.
const std::map<std::string, Help>& OptionHelp() {
  static const std::map<std::string, Help> h = {
      {"--server", {"$DELTAMAP_SERVER or http://127.0.0.1:8080", "the deltamapd to talk to"}},
      {"--key", {"$DELTAMAP_API_KEY", "bearer key (admin for map writes, vehicle for sessions)"}},
      {"--json", {"", "print JSON"}},
      {"--dim", {"", "descriptor dimension D of the frames"}},
      {"--op", {"delta", "descriptor: raw, smooth or delta"}},
      {"-L", {"4", "filter length L, even (a delta: the mean of the next L/2 frames minus the previous L/2)"}},
      {"describe -L", {"16", "filter length L, even"}},
      {"match -L", {"16", "filter length L, even"}},
      {"--pca", {"128", "PCA components kept (0 = no PCA)"}},
      {"match --pca", {"0 (off)", "PCA components fitted on the reference"}},
      {"eval --report --pca", {"0", "PCA components of the report's maps (0 = no PCA)"}},
      {"--seqmatch", {"10", "SeqMatch sequence length Ls"}},
      {"match --seqmatch", {"1 (single frame)", "SeqMatch sequence length Ls"}},
      {"store match --seqmatch", {"the map's", "SeqMatch sequence length Ls (1 = single frame)"}},
      {"--index", {"auto", "search index: auto, exact or flann"}},
      {"match --index", {"exact", "search backend: exact, flann, kdtree or linear"}},
      {"--sequence", {"filter", "sessions' sequence method: filter or seqmatch"}},
      {"match --sequence", {"seqmatch", "sequence method: seqmatch or filter (on the full distance matrix)"}},
      {"--whiten", {"", "shrinkage-whiten the PCA components (a = 3; needs PCA)"}},
      {"--chunk-frames", {"1000", "frames per upload chunk"}},
      {"--positions", {"", "N x 2 positions .npy, uploaded after the commit"}},
      {"--no-wait", {"", "return after the commit instead of waiting for the build"}},
      {"--create", {"", "create the map first (dimension from the file) with the map options above"}},
      {"--batch", {"10", "frames per session batch"}},
      {"--fps", {"as fast as answered", "frames per second to replay at"}},
      {"--session-json", {"{}", "session options as JSON (docs/api.md, \"Sessions\")"}},
      {"--answers", {"", "save every answer as JSON lines to this file"}},
      {"--quiet", {"", "no line per answer"}},
      {"--no-reopen", {"", "fail on a lost session instead of reopening it (404, 502, 503, 504)"}},
      {"--report", {"", "the report's output directory"}},
      {"--reference", {"", "reference traverse .npy"}},
      {"--query", {"", "query traverse .npy"}},
      {"--radius", {"1", "correct within this radius (frames; metres with positions)"}},
      {"eval --radius", {"1,5,10,20", "radii to report (frames; metres with positions)"}},
      {"--recall-k", {"1,5,10", "K values of recall@K"}},
      {"--pca-sweep", {"8,16,32,64,128,256,512,full", "PCA dimensions to sweep (none = no sweep)"}},
      {"--ref-positions", {"", "reference positions, N x 2 .npy (radius in metres)"}},
      {"--query-positions", {"", "query positions, N x 2 .npy (radius in metres)"}},
      {"--title", {"", "the report's title"}},
      {"--prefix", {"report", "prefix of the maps the report makes"}},
      {"--keep-maps", {"", "keep the report's maps on the server"}},
      {"--no-stress", {"", "skip the stress streams"}},
      {"--reference-compat", {"", "the published code's zero padding and zero-sum fallback (parity)"}},
      {"--min-pairs", {"1", "shortest truncated diagonal scored"}},
      {"--checks", {"auto: clamp(N_ref/1000, 128, 4096)", "FLANN checks"}},
      {"--candidates", {"10", "top-K per frame (candidate SeqMatch, recall@K)"}},
      {"--seqmatch-mode", {"auto", "auto, full or candidates"}},
      {"--lag", {"3", "the filter's fixed lag (0 = filtered only)"}},
      {"--velocities", {"", "SeqMatch slopes to search, e.g. 0.8,0.9,1,1.1,1.25"}},
      {"--velocity", {"", "search slopes 0.8..1.2 as well as 1"}},
      {"--causal", {"", "SeqMatch window ends at the query frame (streaming semantics)"}},
      {"--sparse", {"", "the filter on a sparse support seeded by each frame's top candidates"}},
      {"--verbose", {"", "timings on stderr"}},
      {"--out", {"stdout", "output file"}},
      {"--pr-csv", {"", "write the PR curve as CSV"}},
      {"--pr-svg", {"", "write the PR curve as SVG"}},
      {"--stress", {"", "stress.json of synth resample: recovery after jumps, stopped frames"}},
      {"--by-ratio", {"", "threshold answers by ratio instead of score"}},
      {"--precision", {"0.99", "wanted precision"}},
      {"--out-dir", {"", "output directory (created)"}},
      {"--frames", {"2000", "reference frames"}},
      {"synth --dim", {"64", "descriptor dimension"}},
      {"--seed", {"7", "random seed"}},
      {"synth resample --seed", {"1", "random seed"}},
      {"--speed", {"0.8,1.2", "query speed range MIN,MAX (reference frames per query frame)"}},
      {"--offset", {"3", "condition offset"}},
      {"--noise", {"2", "query noise"}},
      {"--correlation", {"0.9", "frame-to-frame correlation of the route"}},
      {"--kind", {"", "constant, piecewise, kidnap or stops"}},
      {"--ratio", {"1.25", "speed ratio (constant)"}},
      {"--ratio-range", {"0.75,1.33", "speed range MIN,MAX (piecewise)"}},
      {"--stops-per-1000", {"4", "stops per 1000 frames (stops)"}},
      {"--size", {"64x32", "output image size WxH"}},
      {"--patch-norm", {"off", "normalise each P x P block (zero mean, unit variance), float32 out"}},
      {"--list", {"", "write the file names, one per line, in row order"}},
      {"--data-dir", {"", "the store directory (required)"}},
      {"--chunk", {"4096", "frames per ingest chunk"}},
      {"store restore --data-dir", {"", "the new data directory to restore into (must not exist)"}},
      {"--id", {"the newest", "backup id to restore"}},
  };
  return h;
}

// What each command takes besides its options, for the help's first line.
const std::map<std::string, const char*>& Positionals() {
  static const std::map<std::string, const char*> p = {
      {"maps", "[list | status MAP | create MAP | delete MAP]"},
      {"upload", "MAP TRAVERSE frames.npy"},
      {"stream", "MAP query.npy"},
      {"eval --report", ""},
      {"eval", "matches.csv|answers.jsonl"},
      {"describe", "IN.npy OUT.npy"},
      {"match", "REF.npy QUERY.npy"},
      {"calibrate", "answers.jsonl"},
      {"synth", ""},
      {"synth resample", "QUERY.npy"},
      {"convert", "IMAGE_DIR OUT.npy"},
      {"slice", "IN.npy START COUNT OUT.npy"},
  };
  return p;
}

Help HelpFor(const std::string& command, const std::string& option) {
  const auto& h = OptionHelp();
  auto it = h.find(command + " " + option);
  if (it == h.end()) it = h.find(option);
  return it == h.end() ? Help{"", ""} : it->second;
}

[[noreturn]] void Exit(int code, const std::string& line) {
  std::fputs(line.c_str(), code == 0 ? stdout : stderr);
  std::exit(code);
}

}  // namespace

Args Parse(int argc, char** argv, int start, const std::string& command, const std::vector<std::string>& with_value,
           const std::vector<std::string>& flags) {
  const auto pos = Positionals().find(command);
  const std::string usage = std::string("deltamap ") + command +
                            (pos != Positionals().end() && *pos->second ? std::string(" ") + pos->second : "") +
                            " [options]";
  CLI::App app(usage, "deltamap " + command);
  app.allow_windows_style_options(false);
  app.positionals_at_end(false);
  std::vector<std::string> positional;
  app.add_option("ARGS", positional, "")->group("");  // named in the first line instead
  std::deque<std::string> storage;                    // stable addresses for the bound values
  std::vector<std::pair<std::string, CLI::Option*>> options;
  for (const std::string& name : with_value) {
    const Help h = HelpFor(command, name);
    storage.emplace_back();
    CLI::Option* o = app.add_option(name, storage.back(), h.text)->type_name("VALUE");
    if (*h.def) o->default_str(h.def);
    o->take_last();
    options.emplace_back(name, o);
  }
  std::vector<std::pair<std::string, CLI::Option*>> flag_options;
  for (const std::string& name : flags)
    flag_options.emplace_back(name, app.add_flag(name)->description(HelpFor(command, name).text));
  for (int i = start; i < argc; ++i) {  // also where an option would take it as its value (eval --report --help)
    if (std::string(argv[i]) == "--help" || std::string(argv[i]) == "-h") Exit(0, app.help());
  }
  try {
    app.parse(argc - start + 1, argv + start - 1);  // argv[start - 1] stands for the program name
  } catch (const CLI::CallForHelp&) {
    Exit(0, app.help());
  } catch (const CLI::ExtrasError& e) {
    Exit(1, "deltamap: unknown option for " + command + ": " + e.what() + " (see deltamap " + command + " --help)\n");
  } catch (const CLI::ParseError& e) {
    Exit(1, "deltamap: " + command + ": " + e.what() + " (see deltamap " + command + " --help)\n");
  }
  Args a;
  a.positional = positional;
  for (size_t i = 0; i < options.size(); ++i) {
    if (options[i].second->count()) a.values[options[i].first] = *std::next(storage.begin(), static_cast<long>(i));
  }
  for (const auto& [name, o] : flag_options) {
    if (o->count()) a.flags[name] = true;
  }
  return a;
}

}  // namespace deltamap::cli
