pub mod anfis;
