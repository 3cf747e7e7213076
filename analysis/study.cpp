#include "analysis/study.hpp"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>

#include "core/fsync.hpp"

namespace granpack::analysis {

namespace fs = std::filesystem;

const std::vector<std::pair<std::string, std::string>>& study_quantities() {
  static const std::vector<std::pair<std::string, std::string>> q = {
      {"mu_wall", "/mu_wall"},
      {"phi_core", "/phi_core"},
      {"phi_section", "/phi_section"},
      {"coordination_core", "/coordination_core"},
      {"coordination_core_no_rattlers", "/coordination_core_no_rattlers"},
      {"height", "/height"},
      {"height_over_R", "/height_over_R"},
      {"janssen_l", "/fits/janssen/l"},
      {"janssen_kappa", "/fits/janssen/kappa"},
      {"modified_janssen_l", "/fits/modified_janssen/l"},
      {"modified_janssen_lbar", "/fits/modified_janssen/lbar"},
      {"modified_janssen_kappa", "/fits/modified_janssen/kappa"},
      {"vanel_clement_a", "/fits/vanel_clement/a"},
      {"vanel_clement_l", "/fits/vanel_clement/l"},
      {"vanel_clement_kappa", "/fits/vanel_clement/kappa"},
      {"vanel_clement_kappa_mu_eff", "/fits/vanel_clement/kappa_mu_eff"},
      {"saturation_depth_over_R", "/fits/saturation_depth_over_R"},
      {"sigma_saturation", "/fits/sigma_saturation"},
      {"coulomb_fraction_side_wall", "/zeta/saturated/side_wall/fraction_near_one"},
      {"coulomb_fraction_bulk", "/zeta/saturated/bulk/fraction_near_one"},
      {"wall_decay_length", "/wall_decay_length"},
      {"wall_weight_fraction", "/force_balance/wall_fraction"},
      {"force_balance_residual", "/force_balance/residual"},
  };
  return q;
}

namespace {

struct Stats {
  double mean = 0, std = 0;
  size_t n = 0;
};

Stats stats_of(const std::vector<double>& v) {
  Stats s;
  s.n = v.size();
  if (v.empty()) return s;
  for (double x : v) s.mean += x;
  s.mean /= static_cast<double>(v.size());
  if (v.size() > 1) {
    double ss = 0;
    for (double x : v) ss += (x - s.mean) * (x - s.mean);
    s.std = std::sqrt(ss / static_cast<double>(v.size() - 1));
  }
  return s;
}

json stats_json(const Stats& s) {
  if (s.n == 0) return {{"mean", nullptr}, {"std", nullptr}, {"n", 0}};
  return {{"mean", s.mean}, {"std", s.n > 1 ? json(s.std) : json(nullptr)}, {"n", s.n}};
}

std::optional<double> number_at(const json& doc, const std::string& pointer) {
  const json::json_pointer p(pointer);
  if (!doc.contains(p)) return std::nullopt;
  const json& v = doc.at(p);
  if (!v.is_number()) return std::nullopt;
  const double x = v.get<double>();
  return std::isfinite(x) ? std::optional<double>(x) : std::nullopt;
}

// The groups in the order their first case appears.
std::vector<std::pair<std::string, std::vector<const CaseResult*>>> grouped(const std::vector<CaseResult>& cases) {
  std::vector<std::pair<std::string, std::vector<const CaseResult*>>> out;
  for (const auto& c : cases) {
    auto it = std::find_if(out.begin(), out.end(), [&](const auto& g) { return g.first == c.group; });
    if (it == out.end())
      out.push_back({c.group, {&c}});
    else
      it->second.push_back(&c);
  }
  return out;
}

std::string csv_value(const json& v) {
  if (v.is_null()) return "";
  if (v.is_string()) return v.get<std::string>();
  return v.dump();
}

std::vector<double> numbers(const json& j) {
  std::vector<double> out;
  if (j.is_array())
    for (const auto& v : j) out.push_back(v.is_number() ? v.get<double>() : 0.0);
  return out;
}

// Mean over the group's cases of a profile y(x) read at the pointers, on the x of the
// first case (the histograms share their bins); cases whose x differ are left out.
std::pair<std::vector<double>, std::vector<double>> mean_histogram(const std::vector<const CaseResult*>& g,
                                                                   const std::string& pointer) {
  std::vector<double> x, y;
  size_t n = 0;
  for (const auto* c : g) {
    const json::json_pointer p(pointer);
    if (!c->report.contains(p)) continue;
    const auto cx = numbers(c->report.at(p).value("x", json::array()));
    const auto cy = numbers(c->report.at(p).value("p", json::array()));
    if (cx.empty() || cx.size() != cy.size()) continue;
    if (x.empty()) x = cx, y.assign(cx.size(), 0.0);
    if (cx != x) continue;
    for (size_t k = 0; k < y.size(); ++k) y[k] += cy[k];
    ++n;
  }
  for (auto& v : y) v /= std::max<size_t>(n, 1);
  return {x, y};
}

// Mean stress against depth over the group's cases, on a grid of 1 d in depth.
std::pair<std::vector<double>, std::vector<double>> mean_stress(const std::vector<const CaseResult*>& g) {
  std::map<long, std::pair<double, int>> bins;
  for (const auto* c : g) {
    const auto& st = c->report.value("stress_zz", json::object());
    const auto z = numbers(st.value("z", json::array())), s = numbers(st.value("sigma", json::array()));
    const double height = c->report.value("height", 0.0);
    for (size_t k = 0; k < z.size() && k < s.size(); ++k) {
      if (z[k] > height) continue;
      auto& b = bins[static_cast<long>(std::floor(height - z[k]))];
      b.first += s[k];
      b.second += 1;
    }
  }
  std::vector<double> h, s;
  for (const auto& [b, v] : bins) {
    h.push_back(b + 0.5);
    s.push_back(v.first / v.second);
  }
  return {h, s};
}

void write_table(const fs::path& path, const std::string& header, const std::vector<std::vector<double>>& cols) {
  std::ofstream out(path);
  out << "# " << header << "\n";
  if (cols.empty()) return;
  for (size_t i = 0; i < cols[0].size(); ++i) {
    for (size_t c = 0; c < cols.size(); ++c) out << (c ? " " : "") << (i < cols[c].size() ? cols[c][i] : 0.0);
    out << "\n";
  }
}

std::string gp_quote(const std::string& s) {
  std::string out;
  for (char c : s) out += c == '\'' ? std::string("''") : c == '_' ? std::string("\\_") : std::string(1, c);
  return "'" + out + "'";
}

}  // namespace

json summarize_study(const std::vector<CaseResult>& cases, const std::vector<std::string>& axes) {
  json groups = json::array();
  for (const auto& [name, members] : grouped(cases)) {
    json g;
    g["group"] = name;
    json axis_values = json::object();
    for (const auto& a : axes)
      if (a != "seed" && members.front()->axis_values.contains(a)) axis_values[a] = members.front()->axis_values[a];
    g["axes"] = axis_values;
    g["seeds"] = members.size();
    json names = json::array();
    for (const auto* c : members) names.push_back(c->name);
    g["cases"] = names;
    for (const auto& [column, pointer] : study_quantities()) {
      std::vector<double> v;
      for (const auto* c : members)
        if (const auto x = number_at(c->report, pointer)) v.push_back(*x);
      g[column] = stats_json(stats_of(v));
    }
    std::vector<double> wall;
    for (const auto* c : members) wall.push_back(c->wall_seconds);
    g["wall_seconds"] = stats_json(stats_of(wall));
    groups.push_back(g);
  }
  return {{"cases", cases.size()}, {"axes", axes}, {"groups", groups}};
}

void write_study_summary(const json& summary, const std::vector<CaseResult>& cases, const std::string& dir_s,
                         bool plots) {
  const fs::path dir(dir_s);
  fs::create_directories(dir);
  write_file_atomically((dir / "summary.json").string(), summary.dump(2) + "\n");

  // CSV: one row per group; the non-seed axes, then mean and std of each quantity.
  std::vector<std::string> axes;
  for (const auto& a : summary["axes"]) axes.push_back(a.get<std::string>());
  axes.erase(std::remove(axes.begin(), axes.end(), "seed"), axes.end());
  std::string csv = "group,seeds";
  for (const auto& a : axes) csv += "," + a;
  std::vector<std::string> columns;
  for (const auto& q : study_quantities()) columns.push_back(q.first);
  columns.push_back("wall_seconds");
  for (const auto& c : columns) csv += "," + c + "_mean," + c + "_std";
  csv += "\n";
  for (const auto& g : summary["groups"]) {
    csv += g["group"].get<std::string>() + "," + g["seeds"].dump();
    // Piece by piece: GCC 12 warns, wrongly, on a literal + a temporary string.
    for (const auto& a : axes) csv.append(",").append(csv_value(g["axes"].value(a, json())));
    for (const auto& c : columns)
      csv.append(",").append(csv_value(g[c]["mean"])).append(",").append(csv_value(g[c]["std"]));
    csv += "\n";
  }
  write_file_atomically((dir / "summary.csv").string(), csv);

  if (!plots || std::system("command -v gnuplot > /dev/null 2>&1") != 0) return;
  const fs::path fig = dir / "figures";
  fs::create_directories(fig);
  const auto groups = grouped(cases);
  // phi_core and kappa per group, with their seed spread.
  {
    std::ofstream out(fig / "groups.dat");
    out << "# index phi_core_mean phi_core_std kappa_vc_mean kappa_vc_std mu_wall group\n";
    size_t k = 0;
    for (const auto& g : summary["groups"]) {
      // A quantity no seed measured (an untrusted fit) is NaN: gnuplot leaves it out.
      auto val = [&](const char* q, const char* f) {
        const auto& v = g[q][f];
        return v.is_number() ? v.get<double>() : (std::string(f) == "std" ? 0.0 : NAN);
      };
      // Every group's wall friction, swept or not, from its reports.
      const double mu_wall = g["mu_wall"]["mean"].is_number() ? g["mu_wall"]["mean"].get<double>() : -1.0;
      out << k++ << " " << val("phi_core", "mean") << " " << val("phi_core", "std") << " "
          << val("vanel_clement_kappa", "mean") << " " << val("vanel_clement_kappa", "std") << " " << mu_wall << " "
          << g["group"].get<std::string>() << "\n";
    }
  }
  std::string gp = "set terminal pngcairo size 1000,650 font 'Sans,12'\nset grid\nset datafile missing 'nan'\n";
  gp +=
      "set output 'phi_core.png'\nset title 'Core packing fraction by case (mean and seed spread)'\n"
      "set ylabel '{/Symbol f}_{core}'\nset xtics rotate by -30 noenhanced\nunset key\nset offsets 0.5,0.5,0,0\n"
      "plot 'groups.dat' u 1:2:3:xtic(7) w yerrorbars pt 7 ps 1.2 lw 2\n";
  gp +=
      "set output 'kappa_mu_wall.png'\nset title '{/Symbol k} = R/(2 {/Symbol m}_w l) of the Vanel-Clement fit'\n"
      "set xlabel '{/Symbol m}_w'\nset ylabel '{/Symbol k}'\nset xtics norotate\nset xtics auto\nset offsets "
      "0.1,0.1,0,0\n"
      "plot 'groups.dat' u ($6 >= 0 ? $6 : 1/0):4:5 w yerrorbars pt 7 ps 1.2 lw 2, "
      "'' u ($6 >= 0 ? $6 : 1/0):4:7 w labels left offset 1,0 font ',9' noenhanced\n"
      "set offsets 0,0,0,0\n";
  std::string stress_plot, pf_plot, zeta_plot;
  for (size_t k = 0; k < groups.size(); ++k) {
    const auto& [name, members] = groups[k];
    const auto [h, s] = mean_stress(members);
    write_table(fig / ("stress_" + std::to_string(k) + ".dat"), "depth_d sigma_zz_mg_per_d2 (seed mean) " + name,
                {h, s});
    const auto [fx, fp] = mean_histogram(members, "/force_distributions/bulk/fn");
    write_table(fig / ("pfn_" + std::to_string(k) + ".dat"), "f_n P(f_n) bulk (seed mean) " + name, {fx, fp});
    const auto [zx, zp] = mean_histogram(members, "/zeta/saturated/side_wall");
    write_table(fig / ("zeta_" + std::to_string(k) + ".dat"),
                "zeta P(zeta)/max side wall, saturated (seed mean) " + name, {zx, zp});
    const std::string sep = k ? ", " : "";
    // gnuplot cycles 8 colours: past them, squares and dashes keep every group apart.
    const std::string style = " lc " + std::to_string(k % 8 + 1) + (k < 8 ? " pt 7 dt 1" : " pt 5 dt 2");
    stress_plot += sep + "'stress_" + std::to_string(k) + ".dat' w lp" + style + " ps 0.5 t " + gp_quote(name);
    pf_plot +=
        sep + "'pfn_" + std::to_string(k) + ".dat' u 1:($2>0?$2:1/0) w lp" + style + " ps 0.5 t " + gp_quote(name);
    zeta_plot += sep + "'zeta_" + std::to_string(k) + ".dat' w l" + style + " lw 2 t " + gp_quote(name);
  }
  if (!groups.empty()) {
    gp +=
        "set key left top\nset output 'stress.png'\nset title 'Vertical stress (seed mean) against depth'\n"
        "set xlabel 'depth h = z_0 - z [d]'\nset ylabel '{/Symbol s}_{zz} [m g/d^2]'\nplot " +
        stress_plot + "\n";
    gp +=
        "set key right top\nset output 'force_distribution.png'\nset title 'Normal contact forces in the bulk'\n"
        "set logscale y\nset yrange [1e-4:*]\nset xrange [0:6]\nset xlabel 'f_n = F_n/<F_n>'\nset ylabel 'P(f_n)'\n"
        "plot " +
        pf_plot + "\nunset logscale y\nset autoscale\n";
    gp +=
        "set key outside right top\nset output 'zeta.png'\nset title 'Mobilization of the side-wall contacts, "
        "depth-independent region'\n"
        "set xrange [0:1.02]\nset yrange [0:1.05]\nset xlabel '{/Symbol z} = F_t/({/Symbol m}_w F_n)'\n"
        "set ylabel 'P({/Symbol z}) / max'\nplot " +
        zeta_plot + "\n";
  }
  std::ofstream(fig / "figures.gp") << gp;
  const std::string cmd = "cd '" + fig.string() + "' && gnuplot figures.gp > gnuplot.log 2>&1";
  (void)std::system(cmd.c_str());
}

}  // namespace granpack::analysis
