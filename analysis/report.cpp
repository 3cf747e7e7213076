// report.json and the plots a researcher would put in a paper, drawn by gnuplot.
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>

#include "analysis/analyze.hpp"
#include "analysis/fits.hpp"
#include "core/fsync.hpp"

namespace granpack::analysis {

namespace fs = std::filesystem;

namespace {

bool have_gnuplot() { return std::system("command -v gnuplot > /dev/null 2>&1") == 0; }

// A data file behind a figure: one header line naming the columns (gnuplot skips it),
// then the rows.
void write_columns(const fs::path& path, const std::string& header, const std::vector<std::vector<double>>& cols) {
  std::ofstream out(path);
  out << "# " << header << "\n";
  if (cols.empty()) return;
  for (size_t i = 0; i < cols[0].size(); ++i) {
    for (size_t c = 0; c < cols.size(); ++c) out << (c ? " " : "") << (i < cols[c].size() ? cols[c][i] : 0.0);
    out << "\n";
  }
}

std::vector<double> vec(const json& j) { return j.get<std::vector<double>>(); }

bool run_gnuplot(const fs::path& dir, const std::string& script) {
  const fs::path path = dir / "plots.gp";
  std::ofstream(path) << script;
  const std::string cmd = "cd '" + dir.string() + "' && gnuplot plots.gp > gnuplot.log 2>&1";
  return std::system(cmd.c_str()) == 0;
}

}  // namespace

void write_report(const json& report, const std::vector<Snapshot>&, const std::string& dir_s, bool plots) {
  const fs::path dir(dir_s);
  fs::create_directories(dir);
  json r = report;
  if (plots && !have_gnuplot()) {
    r["plots"] = "skipped: gnuplot not found";
    plots = false;
  }
  if (plots) {
    // Data files for the plots, kept beside them so the figures can be redrawn.
    const auto& st = report["stress_zz"];
    const double height = report["height"];
    std::vector<double> h, sig, hyd, jan, mjan, vc;
    const auto z = vec(st["z"]), s = vec(st["sigma"]);
    const auto& f = report["fits"];
    const bool fitted = f.contains("rho_g");
    auto number = [](const json& j, const char* k) {
      return j.contains(k) && j[k].is_number() ? j[k].get<double>() : NAN;
    };
    // A fit that is not trusted has null parameters: its curve is drawn from nothing (NaN).
    const double rg = fitted ? f["rho_g"].get<double>() : NAN, sat = fitted ? f["sigma_saturation"].get<double>() : NAN;
    const double lj = fitted ? number(f["janssen"], "l") : NAN, lm = fitted ? number(f["modified_janssen"], "l") : NAN;
    const double av = fitted ? number(f["vanel_clement"], "a") : NAN,
                 lv = fitted ? number(f["vanel_clement"], "l") : NAN;
    for (size_t k = 0; k < z.size(); ++k) {
      if (z[k] > height) continue;
      const double d = height - z[k];
      h.push_back(d);
      sig.push_back(s[k]);
      hyd.push_back(fitted ? rg * d : NAN);
      jan.push_back(janssen(sat / rg, lj, rg, d));
      mjan.push_back(janssen(sat / rg, lm, rg, d));
      vc.push_back(vanel_clement(av, lv, rg, d));
    }
    write_columns(dir / "stress.dat",
                  "h [d]  sigma_zz [m g/d^2]  rho_g_h  janssen  modified_janssen  vanel_clement (nan: no trusted fit)",
                  {h, sig, hyd, jan, mjan, vc});
    write_columns(dir / "phi_radial.dat", "r [d]  phi(r)",
                  {vec(report["phi_radial"]["r"]), vec(report["phi_radial"]["phi"])});
    const auto& fd = report["force_distributions"];
    const bool cone = fd.contains("cone");  // a hopper's pack
    for (const char* pop : {"bulk", "side_wall", "base", "cone"}) {
      if (!fd.contains(pop)) continue;
      write_columns(dir / (std::string("pfn_") + pop + ".dat"), std::string("f_n/<f_n>  P  (") + pop + ")",
                    {vec(fd[pop]["fn"]["x"]), vec(fd[pop]["fn"]["p"])});
      write_columns(dir / (std::string("pft_") + pop + ".dat"), std::string("f_t/<f_t>  P  (") + pop + ")",
                    {vec(fd[pop]["ft"]["x"]), vec(fd[pop]["ft"]["p"])});
    }
    const auto& zt = report["zeta"];
    for (const char* reg : {"saturated", "hydrostatic"})
      for (const char* pop : {"bulk", "side_wall", "cone"})
        if (zt[reg].contains(pop))
          write_columns(dir / (std::string("zeta_") + reg + "_" + pop + ".dat"),
                        std::string("zeta = F_t/(mu F_n)  P/max  (") + reg + ", " + pop + "; empty: no contacts there)",
                        {vec(zt[reg][pop]["x"]), vec(zt[reg][pop]["p"])});

    std::string gp = "set terminal pngcairo size 900,650 font 'Sans,12'\nset grid\n";
    gp += "set output 'stress.png'\nset xlabel 'depth h = z_0 - z  [d]'\nset ylabel '{/Symbol s}_{zz}  [m g / d^2]'\n";
    gp += "set key left top\n";
    gp += "set datafile missing 'nan'\n";
    if (fitted) {
      auto pm = [&](double v, const json& e) {
        char buf[64];
        if (e.is_number())
          std::snprintf(buf, sizeof buf, "%.3g +- %.2g", v, e.get<double>());
        else
          std::snprintf(buf, sizeof buf, "%.3g", v);
        return std::string(buf);
      };
      std::string curves =
          "plot 'stress.dat' u 1:2 w p pt 7 ps 0.8 t 'simulation', '' u 1:3 w l lw 1.5 dt 3 "
          "lc rgb 'gray30' t 'hydrostatic {/Symbol r} g h'";
      if (std::isfinite(lj)) curves += ", '' u 1:4 w l lw 2 t 'Janssen, l = " + pm(lj, f["janssen"]["l_error"]) + " d'";
      if (std::isfinite(lm))
        curves += ", '' u 1:5 w l lw 2 t 'modified Janssen, l = " + pm(lm, f["modified_janssen"]["l_error"]) + " d'";
      if (std::isfinite(lv))
        curves += ", '' u 1:6 w l lw 2 dt 2 t 'Vanel-Clement, a = " + pm(av, f["vanel_clement"]["a_error"]) +
                  " d, l = " + pm(lv, f["vanel_clement"]["l_error"]) + " d'";
      // Not saturated: the Janssen forms, which need the asymptote, are not drawn; a trusted
      // Vanel-Clement curve (it needs none) still is, and the label must not deny it.
      if (!f.value("saturated", false)) {
        const std::string what = std::isfinite(lv) ? "deepest slabs still rising: Janssen forms not fitted"
                                                   : "not saturated: no depth-independent region, no fit";
        gp += "set label 1 '" + what + "' at graph 0.35, graph 0.1 tc rgb 'red'\n";
      }
      gp += curves + "\nunset label 1\n";
    } else {
      // No fit at all (a pack too shallow for one): the report's reason on the figure.
      if (f.contains("note") && f["note"].is_string()) {
        std::string note = f["note"].get<std::string>();
        for (size_t at = note.find('\''); at != std::string::npos; at = note.find('\'', at + 2))
          note.insert(at, 1, '\'');  // a quote inside a gnuplot '...' string is doubled
        gp += "set label 1 'no fit: " + note + "' at graph 0.97, graph 0.1 right tc rgb 'red'\n";
      }
      gp += "plot 'stress.dat' u 1:2 w lp pt 7 ps 0.8 t 'simulation'\nunset label 1\n";
    }
    gp +=
        "set output 'phi_radial.png'\nset xlabel 'r  [d]'\nset ylabel '{/Symbol f}(r)'\nunset key\n"
        "plot 'phi_radial.dat' u 1:2 w l lw 2\n";
    gp +=
        "set output 'force_distributions.png'\nset logscale y\nset xlabel 'f = F / <F>'\nset ylabel 'P(f)'\n"
        "set key right top\nset yrange [1e-4:*]\n"
        "plot 'pfn_bulk.dat' u 1:($2>0?$2:1/0) w lp pt 7 ps 0.6 t 'f_n bulk', "
        "'pfn_side_wall.dat' u 1:($2>0?$2:1/0) w lp pt 5 ps 0.6 t 'f_n side wall', "
        "'pfn_base.dat' u 1:($2>0?$2:1/0) w lp pt 9 ps 0.6 t 'f_n base', "
        "'pft_bulk.dat' u 1:($2>0?$2:1/0) w l dt 2 t 'f_t bulk', "
        "'pft_side_wall.dat' u 1:($2>0?$2:1/0) w l dt 2 t 'f_t side wall', "
        "'pft_base.dat' u 1:($2>0?$2:1/0) w l dt 3 t 'f_t base'";
    if (cone)
      gp +=
          ", 'pfn_cone.dat' u 1:($2>0?$2:1/0) w lp pt 11 ps 0.6 t 'f_n cone', "
          "'pft_cone.dat' u 1:($2>0?$2:1/0) w l dt 4 t 'f_t cone'";
    gp += "\n";
    gp +=
        "unset logscale y\nset yrange [0:1.05]\nset output 'zeta.png'\nset xrange [0:1.02]\nset xlabel '{/Symbol z} = "
        "F_t / ({/Symbol m} F_n)'\n"
        "set ylabel 'P({/Symbol z}) / max'\nset key right top\n";
    // Without a trusted stress fit no region is placed (the hydrostatic one lies above the
    // Vanel-Clement crossover, the depth-independent one below saturation): no P(zeta) to
    // draw. Say so on the figure, and why, instead of leaving empty axes (an unsaturated
    // pack is hydrostatic throughout, yet has no crossover to measure from).
    bool any_zeta = false;
    for (const char* reg : {"saturated", "hydrostatic"})
      for (const char* pop : {"bulk", "side_wall", "cone"})
        any_zeta = any_zeta || (zt[reg].contains(pop) && !zt[reg][pop]["x"].empty());
    if (!any_zeta)
      gp +=
          "set label 1 'no P({/Symbol z}): no trusted stress fit places a hydrostatic' at graph 0.5, 0.55 center "
          "tc rgb 'red'\n"
          "set label 2 'or a depth-independent region (report.json: zeta.regions)' at graph 0.5, 0.48 center "
          "tc rgb 'red'\n";
    gp +=
        "plot 'zeta_saturated_bulk.dat' w l lw 2 t 'bulk, depth-independent', "
        "'zeta_saturated_side_wall.dat' w l lw 2 t 'side wall, depth-independent', "
        "'zeta_hydrostatic_bulk.dat' w l dt 2 lw 2 t 'bulk, hydrostatic (above a)', "
        "'zeta_hydrostatic_side_wall.dat' w l dt 2 lw 2 t 'side wall, hydrostatic (above a)'";
    if (cone)
      gp +=
          ", 'zeta_saturated_cone.dat' w l lw 2 t 'cone, depth-independent', "
          "'zeta_hydrostatic_cone.dat' w l dt 2 lw 2 t 'cone, hydrostatic (above a)'";
    gp += "\n";
    r["plots"] = run_gnuplot(dir, gp)
                     ? json::array({"stress.png", "phi_radial.png", "force_distributions.png", "zeta.png"})
                     : json("failed: see gnuplot.log");
  }
  write_file_atomically((dir / "report.json").string(), r.dump(2) + "\n");
}

}  // namespace granpack::analysis
