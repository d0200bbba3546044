//! `xrmbt`: the project's command line.

use xrmbt_train::{cli_data, eval, recording, spc_mpe, track, train};

use std::process::ExitCode;

const USAGE: &str = "usage:
  xrmbt data inspect FILE                       one clip's checks as JSON
  xrmbt data render FILE --frame N --out OUT.png [--body-seed S]
  xrmbt data table DIR [--out docs/DATA-table.md]  the checks of every clip under DIR
  xrmbt data build DIR --out OUT_DIR [--shapes K] [--seed S] [--speeds 0.8,1,1.25] [--split FILE] [--refit] [--depth rendered|surface] [--surface-points N]
        [--body-radius M]                      depth points kept within M of the head column (0.8)
  xrmbt data sequence CLIP --out DIR [--frames N] [--body-seed S] [--height M] [--speed S] [--depth-u16]
        [--sensor default|quest3] [--hand-cutout M]
  xrmbt data record CLIP --out FILE.xrmbtrec [--sensor default|quest3] [--hand-cutout M]
        [--frames N] [--body-seed S] [--height M] [--speed S] [--body-radius M]
                                               the clip as a headset recording (no labels)
  xrmbt data avatar --out FILE.glb [--body-seed S] [--decimate CELL_M]
                                               the Anny body as a skinned glTF (demo avatar)
  xrmbt data recording FILE.xrmbtrec            check a demo recording, print its summary
  xrmbt train synthesis --data DATASET --out RUN [--preset realtime|paper|regression]
        [--latent D] [--blocks N] [--window W] [--sampling-steps K] [--batch B] [--iters N]
        [--minutes M] [--lr 3e-4] [--lr-schedule constant|cosine] [--seed S] [--normalize on|off]
        [--pos-weight W] [--pos-distance-weight W] [--hand-weight W] [--velocity-weight W]
        [--size-invariant on|off] [--balance B] [--weight-decay W] [--dropout P] [--eval-every N]
        [--init WEIGHTS_DIR] [--backend flex|wgpu]
                                               pre-train AGRoL's DiffMLP (resumes RUN)
  xrmbt train plot RUN                          redraw RUN/curves.png from RUN/log.csv
  xrmbt train spc-mpe --data DATASET --synthesis SYNTH_RUN --out RUN [--batch B] [--iters N]
        [--minutes M] [--mpe-latent D] [--mpe-blocks N] [--spc-encoder 64,128,256]
        [--spc-decoder 128,64] [--spc-feature F] [--pos-weight 0.01] [--ce-weight 0.1] [--spc-weight 0.01]
        [--lr 3e-4] [--lr-schedule constant|cosine] [--seed S] [--normalize on|off] [--ik-legs] [--label-centroids]
        [--balance 0..1] [--synthesis-noise S] [--mirrored-synthesis Q] [--legs-in-view-share Q] [--pc-weight W] [--ema D]
        [--init WEIGHTS_DIR] [--unlabeled RECORDINGS_DIR] [--unlabeled-batch N]
        [--unlabeled-loss spc|pc] [--depth-delay FRAMES] [--backend flex|wgpu]
                                               SPC + MPE on the frozen synthesis (resumes RUN)
  xrmbt eval --weights DIR --mocap DIR --out results.json [--action-table] [--joint-table] [--split train|validation|test] [--subjects a,b]
        [--max-frames N] [--seed S] [--no-depth] [--mirror-twin off|depth|all] [--residual-smoothing A] [--sensor default|quest3] [--hand-cutout M]
        [--body-radius M (default: the SPC's)] [--depth-legs on|off|name=value,…] [--foot-lock name=value,…] [--leg-lead FRAMES[,SMOOTHING]]
                                               IK baseline, AGRoL and XR-MBT on simulated headsets
  xrmbt track SEQUENCE_DIR --out FILE.json [--weights DIR] [--no-depth] [--mirror-twin off|depth|all] [--no-depth-legs]
                                               the SDK tracker, natively, over a sequence";

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let result = match args
        .iter()
        .map(String::as_str)
        .collect::<Vec<_>>()
        .as_slice()
    {
        ["data", "inspect", file] => cli_data::inspect(file),
        ["data", "render", rest @ ..] => cli_data::render(rest),
        ["data", "table", rest @ ..] => cli_data::table(rest),
        ["data", "build", rest @ ..] => cli_data::build(rest),
        ["data", "sequence", rest @ ..] => cli_data::sequence(rest),
        ["data", "record", rest @ ..] => cli_data::record(rest),
        ["data", "avatar", rest @ ..] => cli_data::avatar(rest),
        ["data", "proportions", rest @ ..] => cli_data::proportions(rest),
        ["data", "recording", rest @ ..] => recording::inspect(rest),
        ["train", "synthesis", rest @ ..] => train::synthesis(rest),
        ["train", "spc-mpe", rest @ ..] => spc_mpe::train(rest),
        ["train", "plot", run] => {
            let run = std::path::Path::new(run);
            train::plot(&run.join("log.csv"), &run.join("curves.png"))
        }
        ["eval", rest @ ..] => eval::eval(rest),
        ["track", rest @ ..] => track::track(rest),
        ["--help"] | ["-h"] | ["help"] => {
            println!("{USAGE}");
            Ok(())
        }
        _ => Err(format!("unrecognised arguments\n{USAGE}").into()),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("xrmbt: {e}");
            ExitCode::FAILURE
        }
    }
}
