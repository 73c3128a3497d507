//! `jamrec moduli PACKING.json|.xyz|.data`.

use std::path::PathBuf;

use clap::Args;
use jamrec::elastic::{NewtonParams, PackingReport, measure_packing, relax_packing};
use jamrec::minimize::FireParams;
use jamrec::packing_file::{self, PackingFile};

use crate::Failure;

/// Flags of `jamrec moduli`.
#[derive(Debug, Args)]
pub struct ModuliArgs {
    /// Packing file: JSON {"dim", "alpha", "box_length", "strain"
    /// (optional), "diameters": [...], "positions": [[x, y(, z)], ...]} in
    /// sigma_s units; or extended XYZ (.xyz, .extxyz: Lattice, pos, diameter
    /// or radius; the first frame) or a LAMMPS data file (.data, .lmp,
    /// .lammps: atom_style sphere, image flags unwrapped), as `jamrec
    /// export`, ASE, OVITO and LAMMPS write them. The cell must be jamrec's
    /// box to rounding (1e-13 L): a = (L, 0, 0), b = (gamma L, L, 0), c = (0,
    /// 0, L), any tilt gamma (LAMMPS: xy, with xz = yz = 0); a rotated,
    /// general triclinic or rectangular cell is refused
    packing: PathBuf,
    /// Exponent alpha of the pair potential [default: the file's; needed for
    /// an extxyz or LAMMPS file that does not say]
    #[arg(long)]
    alpha: Option<f64>,
    /// Print JSON instead of the human report
    #[arg(long)]
    json: bool,
    /// Skip the numerical G (strain steps with re-minimization)
    #[arg(long)]
    no_numeric: bool,
    /// Strain step of the numerical G [default: 1e-6, see the README]
    #[arg(long)]
    dgamma: Option<f64>,
    /// Relax the packing to force balance on jamrec's potential before
    /// measuring it, at fixed box: Newton's method at fixed contact network;
    /// where it cannot finish, FIRE and Newton again (the protocol's
    /// minimizers). Without it the packing is measured as given. Either way
    /// the report gives its force balance: the largest net force on a
    /// backbone particle over the mean contact force, and that ratio in
    /// units of its rounding floor eps (L k_max + f_max) / <|f_ij|> (within 4
    /// floors is what the protocol calls converged). A packing that does not
    /// jam (relaxed to P = 0) is refused with one line, exit 2
    #[arg(long)]
    relax: bool,
}

/// The report of the file's packing, relaxed first with `relax`.
fn measure<const D: usize>(
    file: &PackingFile,
    fire: &FireParams,
    numeric: Option<f64>,
    relax: bool,
) -> Result<PackingReport, Failure> {
    let mut packing = file.to_packing::<D>();
    let relaxed = relax
        .then(|| relax_packing(&mut packing, file.alpha, fire, &NewtonParams::default()))
        .transpose()
        .map_err(Failure::input)?;
    let mut report = measure_packing::<D>(&packing, file.alpha, fire, numeric);
    report.relax = relaxed;
    Ok(report)
}

pub fn run(args: ModuliArgs) -> Result<(), Failure> {
    let file = packing_file::load_any(&args.packing, args.alpha).map_err(Failure::input)?;
    let dgamma = args.dgamma.unwrap_or(1e-6);
    if !(dgamma.is_finite() && dgamma > 0.0) {
        return Err(Failure::input(anyhow::anyhow!(
            "--dgamma must be a positive finite number, got {dgamma}"
        )));
    }
    let numeric = (!args.no_numeric).then_some(dgamma);
    let fire = FireParams::default();
    let report = match file.dim {
        2 => measure::<2>(&file, &fire, numeric, args.relax)?,
        _ => measure::<3>(&file, &fire, numeric, args.relax)?,
    };
    if args.json {
        let text = serde_json::to_string_pretty(&report).map_err(Failure::run)?;
        return crate::print_out(&format!("{text}\n"));
    }
    use std::fmt::Write;
    let mut o = String::new();
    let _ = writeln!(
        o,
        "packing {} ({}D, N = {}, alpha = {})",
        args.packing.display(),
        file.dim,
        report.n,
        file.alpha
    );
    if let Some(r) = &report.relax {
        let _ = writeln!(
            o,
            "relaxed (--relax)      {}: {} Newton steps ({}), {} FIRE iterations{}, largest move {:.3e}",
            r.method,
            r.newton_steps,
            r.newton,
            r.fire_iterations,
            r.fire.map_or(String::new(), |s| format!(" ({s})")),
            r.max_displacement
        );
    }
    let _ = writeln!(o, "phi                    {:.12}", report.phi);
    let _ = writeln!(o, "contacts (all)         {}", report.n_contacts_all);
    let _ = writeln!(o, "rattlers               {}", report.n_rattlers);
    let _ = writeln!(o, "N' (non-rattlers)      {}", report.n_nonrattlers);
    let _ = writeln!(o, "N_c (backbone)         {}", report.n_contacts);
    let _ = writeln!(o, "N_c - N_c^0            {}", report.excess_contacts);
    let _ = writeln!(o, "energy                 {:.12e}", report.energy);
    let _ = writeln!(o, "stress (row-major)     {:?}", report.stress);
    let _ = writeln!(o, "pressure P             {:.12e}", report.pressure);
    let _ = writeln!(o, "shear stress Sigma     {:.12e}", report.shear_stress);
    let _ = writeln!(o, "G = G_a - G_n          {:.12e}", report.g);
    let _ = writeln!(o, "G_a                    {:.12e}", report.g_affine);
    let _ = writeln!(o, "G_n                    {:.12e}", report.g_nonaffine);
    match report.g_numeric {
        Some(g) => {
            let _ = writeln!(o, "G numeric (dgamma {dgamma:e}) {g:.12e}");
        }
        None => {
            let _ = writeln!(o, "G numeric              (skipped)");
        }
    }
    let _ = writeln!(o, "B                      {:.12e}", report.bulk);
    match (
        report.force_balance_floors,
        report.max_force_ratio,
        report.force_floor_ratio,
    ) {
        (Some(floors), Some(ratio), Some(floor)) => {
            let _ = writeln!(o, "force balance (floors) {floors:.3}");
            let _ = writeln!(o, "max |F_i| / <|f_ij|>   {ratio:.3e} (floor {floor:.3e})");
        }
        _ => {
            let _ = writeln!(o, "force balance (floors) (no backbone)");
        }
    }
    let _ = writeln!(
        o,
        "solver                 {} {}",
        report.solver, report.solver_note
    );
    crate::print_out(&o)
}
