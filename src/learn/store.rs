//! Little-endian binary files of `f32` arrays, for the training state that is not a
//! network: PPO-CMA's sample history and the environments' unfinished episodes.

use std::io::{Read, Write};
use std::path::Path;

/// Writes `arrays` (each with its length) to `path`.
pub fn write_arrays(path: &Path, arrays: &[&[f32]]) -> Result<(), String> {
    let mut bytes = Vec::new();
    bytes.extend_from_slice(&(arrays.len() as u64).to_le_bytes());
    for a in arrays {
        bytes.extend_from_slice(&(a.len() as u64).to_le_bytes());
        for v in *a {
            bytes.extend_from_slice(&v.to_le_bytes());
        }
    }
    std::fs::File::create(path)
        .and_then(|mut f| f.write_all(&bytes))
        .map_err(|e| format!("cannot write {}: {e}", path.display()))
}

/// Reads what [`write_arrays`] wrote; a short or garbled file is an error naming it.
pub fn read_arrays(path: &Path) -> Result<Vec<Vec<f32>>, String> {
    let mut bytes = Vec::new();
    std::fs::File::open(path)
        .and_then(|mut f| f.read_to_end(&mut bytes))
        .map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    let cut = || {
        format!(
            "{}: the file is cut short or not an array file",
            path.display()
        )
    };
    let mut at = 0usize;
    let u64_at = |at: &mut usize| -> Result<u64, String> {
        let b = bytes.get(*at..*at + 8).ok_or_else(cut)?;
        *at += 8;
        Ok(u64::from_le_bytes(b.try_into().expect("8 bytes")))
    };
    let count = u64_at(&mut at)?;
    let mut arrays = Vec::new();
    for _ in 0..count {
        let len = u64_at(&mut at)? as usize;
        let end = len
            .checked_mul(4)
            .and_then(|b| b.checked_add(at))
            .ok_or_else(cut)?;
        let b = bytes.get(at..end).ok_or_else(cut)?;
        arrays.push(
            b.chunks_exact(4)
                .map(|c| f32::from_le_bytes(c.try_into().expect("4 bytes")))
                .collect(),
        );
        at = end;
    }
    if at != bytes.len() {
        return Err(cut());
    }
    Ok(arrays)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn arrays_round_trip_and_a_cut_file_is_refused() {
        let path = std::env::temp_dir().join(format!("agvuav-arrays-{}", std::process::id()));
        write_arrays(&path, &[&[1.0, -2.5], &[], &[f32::MAX]]).unwrap();
        let back = read_arrays(&path).unwrap();
        assert_eq!(back, vec![vec![1.0, -2.5], vec![], vec![f32::MAX]]);
        let bytes = std::fs::read(&path).unwrap();
        std::fs::write(&path, &bytes[..bytes.len() - 1]).unwrap();
        assert!(read_arrays(&path).unwrap_err().contains("cut short"));
    }
}
